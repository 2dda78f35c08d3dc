"""Settings as dataclasses, one source of truth for defaults, help, ``config.json`` and the command line.

Every stage's settings are one dataclass whose fields each carry an *attribute docstring* (a string literal on
the line after the field, as PEP 257 describes); nested dataclasses group settings by concern. From a dataclass
this module makes:

- argparse options (:func:`add_dataclass_args`): one flag per leaf field, nested fields prefixed with their
  path (``--solver.adam-steps``, ``--align.solver.adam-steps``); the help text is the field's docstring and its
  default. ``Literal[...]`` types become choices, ``bool`` a ``--x/--no-x`` pair, ``X | None`` also accepts
  ``none``, a tuple takes its values one after another (``tuple[X, ...]``: any number of them), a field without
  a default is a required option. Flags not
  given on the command line keep the value of the base config, so ``--config FILE`` + flags means "FILE, with
  these flags changed" (:func:`from_args`).
- ``config.json`` (:func:`write_config` / :func:`read_config`): ``{"type", "version", "config"}`` with the nested
  settings as plain JSON; reading is strict (an unknown or mistyped key is an :class:`InputError` naming it).

Standard library only, so a command's parser costs no heavy import.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import textwrap
import types
import typing
from functools import cache
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

from shared.errors import InputError

T = TypeVar("T")

DEFAULT_MAX_SIZE = 512
"""Long image side (pixels) of alignment and training unless set: the size the end-to-end figures were measured at."""


# ------------------------------------------------------------------------------------------- field docs


@cache
def field_docs(cls: type) -> dict[str, str]:
    """``{field: docstring}`` of a dataclass, read from the attribute docstrings in its source."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            src = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(src).body[0].body
        for a, b in zip(body, body[1:] + [None], strict=True):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    """``(X, True)`` for ``X | None``, else ``(tp, False)``."""
    if get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(get_args(tp)) == 2:
            return args[0], True
    return tp, False


def _is_config(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def leaves(cls: type, prefix: str = "") -> list[tuple[str, Any, Any, str]]:
    """Every leaf setting of ``cls`` as ``(dotted path, type, default, doc)``, nested dataclasses expanded."""
    out = []
    hints, docs = _hints(cls), field_docs(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        path = prefix + f.name
        if _is_config(tp):
            out += leaves(tp, path + ".")
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        out.append((path, tp, default, docs.get(f.name, "")))
    return out


def flag(path: str) -> str:
    """The command-line flag of a dotted settings path: ``solver.adam_steps`` -> ``--solver.adam-steps``."""
    return "--" + path.replace("_", "-")


# ---------------------------------------------------------------------------------------------- argparse


def _show(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple):
        return " ".join(_show(x) for x in v)
    return str(v)


def _scalar(tp: Any, optional: bool, path: str):  # noqa: ANN202
    def conv(text: str):  # noqa: ANN202
        if optional and text.strip().lower() == "none":
            return None
        try:
            return tp(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(f"{flag(path)}: {text!r} is not a {tp.__name__}") from e
    conv.__name__ = getattr(tp, "__name__", "value")
    return conv


def add_dataclass_args(parser: argparse.ArgumentParser, cls: type, prefix: str = "",
                       exclude: tuple[str, ...] = (), defaults: dict[str, Any] | None = None,
                       title: str | None = None, description: str | None = None,
                       config_file: bool = False) -> None:
    """One option per leaf field of ``cls`` (see the module docs); ``exclude`` names dotted paths (without
    ``prefix``) the command supplies otherwise (e.g. a positional ``dataset``). Values default to "not given";
    ``defaults`` ({dotted path: value}) are the defaults the help shows where the command's base config differs
    from ``cls()`` (pass the same dict to :func:`override` for the base given to :func:`from_args`). With
    ``title`` the top-level settings form a help section of that name (and ``description``), each nested group
    one titled ``TITLE: HEAD settings``; without, they join the parser's options. ``config_file``: the command
    takes ``--config FILE`` (:func:`add_config_args`), which can supply the required settings, so
    :func:`from_args` checks them, not argparse."""
    if not isinstance(parser, argparse.ArgumentParser):
        # argparse never prints a group nested in a group: the nested settings would vanish from --help
        raise TypeError("add_dataclass_args takes the parser itself (name its section with title=)")
    groups: dict[str, Any] = {}
    for path, tp, default, doc in leaves(cls):
        if path in exclude or any(path.startswith(e + ".") for e in exclude):
            continue
        if not doc:
            raise TypeError(f"{cls.__name__}.{path} has no docstring (every setting documents itself)")
        full = prefix + path
        head = full.rsplit(".", 1)[0] if "." in full else ""
        if head not in groups:
            if head:
                groups[head] = parser.add_argument_group(f"{title}: {head} settings" if title else f"{head} settings")
            else:
                groups[head] = parser.add_argument_group(title, description) if title else parser
        g = groups[head]
        text = doc.replace("%", "%%")
        if defaults and path in defaults:
            default = defaults[path]
        required = default is dataclasses.MISSING
        text += ((" (required, or from --config)" if config_file else " (required)") if required else
                 f" (default: {_show(default)})".replace("%", "%%"))
        kw: dict[str, Any] = {"dest": full, "default": argparse.SUPPRESS, "help": text}
        if required and not config_file:
            kw["required"] = True
        base, optional = _unwrap_optional(tp)
        if base is bool:
            g.add_argument(flag(full), action=argparse.BooleanOptionalAction, **kw)
            continue
        if get_origin(base) is Literal:
            choices = list(get_args(base)) + ([None] if optional else [])
            g.add_argument(flag(full), type=_scalar(type(choices[0]), optional, full), choices=choices,
                           metavar="{" + ",".join(
                _show(c) for c in choices) + "}", **kw)
            continue
        if get_origin(base) is tuple:
            args = get_args(base)
            n = None if args[1:] == (Ellipsis,) else len(args)
            if n is not None and not optional:
                g.add_argument(flag(full), type=_scalar(args[0], False, full), nargs=n,
                               metavar=args[0].__name__.upper(), **kw)
            else:  # any number of values (tuple[X, ...]), or n of them or ``none`` (tuple[...] | None)
                g.add_argument(flag(full), type=_scalar(args[0], optional, full), nargs="+", action=_TupleAction,
                               metavar=(args[0].__name__.upper() + ("|none" if optional else ""),
                                        args[0].__name__.upper()), n=n, optional=optional, **kw)
            continue
        if base not in (int, float, str, Path):
            raise TypeError(f"{cls.__name__}.{path}: type {tp} has no command-line form")
        metavar = ("PATH" if base is Path else base.__name__.upper()) + ("|none" if optional else "")
        g.add_argument(flag(full), type=_scalar(base, optional, full), metavar=metavar, **kw)


class _TupleAction(argparse.Action):
    """The values of a tuple setting taken with ``nargs="+"``: exactly ``n`` of them (None: any number) or, for
    an optional one, the single word ``none``."""

    def __init__(self, *args: Any, n: int | None = None, optional: bool = False, **kw: Any):
        super().__init__(*args, **kw)
        self.n, self.optional = n, optional

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        if self.optional and values == [None]:
            setattr(namespace, self.dest, None)
            return
        if None in values or (self.n is not None and len(values) != self.n):
            want = f"{self.n} values" if self.n is not None else "values"
            raise argparse.ArgumentError(self, f"expected {want}" + (" or none" if self.optional else ""))
        setattr(namespace, self.dest, tuple(values))


def from_args(cls: type[T], args: argparse.Namespace, base: T | None = None, prefix: str = "",
              exclude: tuple[str, ...] = ()) -> T:
    """``base`` (default: ``cls()`` with its required settings from ``args``, or ``--config FILE`` when the command
    has it and it was given) with every setting given on the command line applied (``prefix`` and ``exclude`` as
    given to :func:`add_dataclass_args`)."""
    over = {p: (tuple(v) if isinstance(v, list) else v) for p, v in _given(cls, args, prefix, exclude).items()}
    if base is None:
        path = getattr(args, "config", None)
        if path:
            base = read_config(path, cls)
        else:
            required = [f.name for f in dataclasses.fields(cls) if f.init and f.default is dataclasses.MISSING
                        and f.default_factory is dataclasses.MISSING]
            if missing := [flag(prefix + name) for name in required if name not in over]:
                raise InputError(f"{', '.join(missing)} required (or --config FILE, an earlier config.json)")
            base = cls(**{name: over.pop(name) for name in required})
    return override(base, over)


def _given(cls: type, args: argparse.Namespace, prefix: str = "", exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    paths = [p for p, *_ in leaves(cls) if p not in exclude and not any(p.startswith(e + ".") for e in exclude)]
    return {p: v for p in paths if (v := getattr(args, prefix + p, _NOT_GIVEN)) is not _NOT_GIVEN}


def given_flags(cls: type, args: argparse.Namespace, prefix: str = "", exclude: tuple[str, ...] = ()) -> list[str]:
    """The flags of :func:`add_dataclass_args`' options of ``cls`` given on the command line (for a command that
    refuses settings which do not apply, by name)."""
    return [flag(prefix + p) for p in _given(cls, args, prefix, exclude)]


_NOT_GIVEN = object()


def setting(cfg: Any, path: str) -> Any:
    """The value of the dotted settings path ``path`` in ``cfg`` (``"align.solver.method"``)."""
    for name in path.split("."):
        cfg = getattr(cfg, name)
    return cfg


def to_flags(cfg: T, base: T, exclude: tuple[str, ...] = ()) -> list[str]:
    """The command line that turns ``base`` into ``cfg`` (:func:`add_dataclass_args`' flags, no prefix): one flag
    per leaf setting whose value differs, so a command started with them makes the same settings."""
    argv: list[str] = []
    for path, tp, *_ in leaves(type(cfg)):
        if path in exclude or any(path.startswith(e + ".") for e in exclude):
            continue
        v = setting(cfg, path)
        if v == setting(base, path):
            continue
        if _unwrap_optional(tp)[0] is bool and v is not None:
            argv.append(flag(path) if v else "--no-" + flag(path)[2:])
        elif isinstance(v, tuple):
            argv += [flag(path), *(_show(x) for x in v)]
        else:
            argv += [flag(path), _show(v)]
    return argv


def override(cfg: T, changes: dict[str, Any]) -> T:
    """A copy of ``cfg`` with ``{dotted path: value}`` changed (``{"solver.stride": 2}``); checks the paths."""
    nested: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cfg)}
    for path, v in changes.items():
        head, _, rest = path.partition(".")
        if head not in names:
            raise InputError(f"{type(cfg).__name__} has no setting {path!r}")
        if rest:
            nested.setdefault(head, {})[rest] = v
        else:
            top[head] = v
    for head, sub in nested.items():
        top[head] = override(getattr(cfg, head), sub)
    return dataclasses.replace(cfg, **top)


# ------------------------------------------------------------------------------------------- config.json


def check_non_negative(cfg: Any, names: tuple[str, ...], where: str) -> None:
    """An InputError naming the first of ``cfg``'s settings ``names`` that is negative (``where`` prefixes the
    setting's name: ``"train: "``, ``"align.solver."``)."""
    for name in names:
        if getattr(cfg, name) < 0:
            raise InputError(f"{where}{name} {getattr(cfg, name)} must not be negative")


def to_dict(cfg: Any) -> dict[str, Any]:
    """The settings as plain JSON values (nested dicts; tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=_path_text))


def _path_text(v: Any) -> str:
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"a setting of type {type(v).__name__} has no config.json form")


def from_dict(cls: type[T], data: dict[str, Any], where: str = "config") -> T:
    """``cls`` from :func:`to_dict`'s form; unknown keys and wrong types are an InputError naming the key.
    Missing keys keep their defaults (a file from an older version still reads)."""
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected an object of {cls.__name__} settings, got {type(data).__name__}")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kw: dict[str, Any] = {}
    for k, v in data.items():
        if k not in fields:
            raise InputError(f"{where}: unknown setting {k!r} of {cls.__name__} (known: {', '.join(fields)})")
        kw[k] = _value(hints[k], v, f"{where}.{k}")
    try:
        return cls(**kw)
    except TypeError as e:
        raise InputError(f"{where}: {e}") from e


def _value(tp: Any, v: Any, where: str) -> Any:
    base, optional = _unwrap_optional(tp)
    if v is None:
        if optional:
            return None
        raise InputError(f"{where}: may not be null")
    if _is_config(base):
        return from_dict(base, v, where)
    if get_origin(base) is Literal:
        if isinstance(v, bool) and {"on", "off"} <= set(get_args(base)):  # a switch that was a boolean before
            v = "on" if v else "off"
        if v not in get_args(base):
            raise InputError(f"{where}: {v!r} is not one of {', '.join(map(str, get_args(base)))}")
        return v
    if get_origin(base) is tuple:
        args = get_args(base)
        if args[1:] == (Ellipsis,) and isinstance(v, list):
            args = (args[0],) * len(v)
        if not isinstance(v, list) or len(v) != len(args):
            raise InputError(f"{where}: expected a list of {len(args)} values, got {v!r}")
        return tuple(_value(a, x, where) for a, x in zip(args, v, strict=True))
    ok = {bool: isinstance(v, bool), int: isinstance(v, int) and not isinstance(v, bool),
          float: isinstance(v, (int, float)) and not isinstance(v, bool), str: isinstance(v, str),
          Path: isinstance(v, str)}.get(base)
    if ok is None:
        return v
    if not ok:
        raise InputError(f"{where}: expected {base.__name__}, got {v!r}")
    return float(v) if base is float else Path(v) if base is Path else v


def write_config(cfg: Any, out_dir: str | Path) -> Path:
    """``OUT/config.json``: the full settings an output folder was made with (``--config`` reruns from it)."""
    from exploregs import __version__
    from shared.files import write_json

    p = Path(out_dir) / "config.json"
    parts = {f.name: _hints(type(cfg))[f.name].__name__ for f in dataclasses.fields(cfg)
             if _is_config(_hints(type(cfg))[f.name])}
    doc = {"type": type(cfg).__name__, "version": __version__, "parts": parts, "config": to_dict(cfg)}
    return write_json(p, doc)


def read_config(path: str | Path, cls: type[T]) -> T:
    """Settings of type ``cls`` from a ``config.json`` (an output folder's, or the folder itself). A file of a
    larger tree that holds ``cls`` as one of its ``parts`` gives that part (a run's config.json to ``train``)."""
    p = Path(path)
    if p.is_dir():
        p = p / "config.json"
    if not p.is_file():
        raise InputError(f"--config {path}: file not found")
    try:
        doc = json.loads(p.read_text())
    except ValueError as e:
        raise InputError(f"--config {p}: not valid JSON ({e})") from e
    if not isinstance(doc, dict) or "config" not in doc or "type" not in doc:
        raise InputError(f"--config {p}: not a config.json written by exploregs (needs 'type' and 'config')")
    kind, data = doc["type"], doc["config"]
    if kind == cls.__name__:
        return from_dict(cls, data, str(p))
    for name, part in (doc.get("parts") or {}).items():
        if part == cls.__name__ and isinstance(data, dict) and name in data:
            return from_dict(cls, data[name], f"{p}: {name}")
    raise InputError(f"--config {p}: holds {kind} settings, not {cls.__name__}")


def add_config_args(parser: argparse.ArgumentParser, cls: type, exclude: tuple[str, ...] = ()) -> None:
    """``--config FILE`` plus one option per setting of ``cls`` (:func:`add_dataclass_args`)."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help=f"config.json of an earlier output folder ({cls.__name__} settings, or a larger tree "
                             "holding them): start from it; the flags given here override it")
    add_dataclass_args(parser, cls, exclude=exclude, config_file=True)
