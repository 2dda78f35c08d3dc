"""Vocabulary (k-majority tree, tf-idf, Eq. 4), inverted index and descriptor matching against references."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edge.database import Database
from edge.features import FeatureExtractor, match_descriptors, match_descriptors_reference
from edge.vocabulary import (
    DEFAULT_PATH,
    BowVector,
    Vocabulary,
    default_vocabulary,
    score,
    score_reference,
    train_vocabulary,
)
from shared.errors import InputError


def _sets(seed: int = 0, n_images: int = 12, per: int = 150) -> list[np.ndarray]:
    """Descriptors with structure: noisy copies of a few prototypes, so clusters exist."""
    rng = np.random.default_rng(seed)
    protos = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    out = []
    for _ in range(n_images):
        d = protos[rng.integers(0, len(protos), per)].copy()
        flips = rng.random((per, 256)) < 0.05
        out.append(d ^ np.packbits(flips, axis=1))
    return out


@pytest.fixture(scope="module")
def small_vocab() -> Vocabulary:
    return train_vocabulary(_sets(), k=4, levels=4, seed=3)


def test_training_is_deterministic_and_seed_matters(small_vocab: Vocabulary) -> None:
    again = train_vocabulary(_sets(), k=4, levels=4, seed=3)
    for a in ("centers", "first_child", "n_children", "word_of_node", "idf"):
        assert np.array_equal(getattr(small_vocab, a), getattr(again, a))
    other = train_vocabulary(_sets(), k=4, levels=4, seed=4)
    assert not (len(other.centers) == len(small_vocab.centers)
                and np.array_equal(other.centers, small_vocab.centers))


def test_tree_shape(small_vocab: Vocabulary) -> None:
    v = small_vocab
    assert v.n_children.max() <= v.k
    assert v.n_words == int((v.n_children == 0).sum())
    # idf = log(N / N_w) is non-negative, and positive for words not in every image
    assert np.all(v.idf >= 0) and np.any(v.idf > 0)


def test_file_round_trip(tmp_path, small_vocab: Vocabulary) -> None:
    p = tmp_path / "v.npz"
    small_vocab.save(p)
    back = Vocabulary.load(p)
    assert back.k == small_vocab.k and back.levels == small_vocab.levels and back.meta == small_vocab.meta
    for a in ("centers", "first_child", "n_children", "word_of_node"):
        assert np.array_equal(getattr(back, a), getattr(small_vocab, a))
    assert np.allclose(back.idf, small_vocab.idf, atol=1e-6)
    d = _sets(seed=9, n_images=1)[0]
    assert np.array_equal(back.words(d), small_vocab.words(d))
    with np.load(p) as z:  # the documented keys
        assert {"format", "k", "levels", "centers", "first_child", "n_children", "word_of_node", "idf",
                "meta"} <= set(z.files)
        assert json.loads(str(z["meta"]))["seed"] == 3


def test_load_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(InputError, match="missing.npz"):
        Vocabulary.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="bad.npz"):
        Vocabulary.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(InputError, match="other.npz"):
        Vocabulary.load(other)


def test_fast_transform_matches_reference(small_vocab: Vocabulary) -> None:
    rng = np.random.default_rng(1)
    for d in (_sets(seed=5, n_images=1)[0], rng.integers(0, 256, (200, 32), dtype=np.uint8)):
        assert np.array_equal(small_vocab.words(d), small_vocab.words_reference(d))
        assert np.allclose(small_vocab.transform(d).dense(small_vocab.n_words), small_vocab.transform_reference(d))


def test_shipped_vocabulary_matches_reference_on_real_frame(tum_dir) -> None:
    from shared.datasets import open_dataset

    v = default_vocabulary()
    assert DEFAULT_PATH.stat().st_size <= 10 * 2 ** 20
    assert not any("fox" in n.lower() for n in v.meta["training_images"])
    ds = open_dataset(tum_dir, "535.4,539.2,320.1,247.6")
    d = FeatureExtractor().extract(ds.image(0, 320))[0].descriptors[:150]
    assert np.array_equal(v.words(d), v.words_reference(d))
    w, nodes = v.words_and_nodes(d, 2)
    assert np.array_equal(w, v.words(d)) and len(nodes) == len(d)


def test_bad_descriptors() -> None:
    v = train_vocabulary(_sets(n_images=3), k=3, levels=2)
    with pytest.raises(InputError, match="Nx32 uint8"):
        v.words(np.zeros((5, 16), np.uint8))
    with pytest.raises(InputError, match="Nx32 uint8"):
        v.words(np.zeros((5, 32), np.float32))
    assert len(v.transform(np.zeros((0, 32), np.uint8))) == 0


# ------------------------------------------------------------------------------------------- Eq. 4


def test_eq4_identical_is_one_disjoint_is_zero(small_vocab: Vocabulary) -> None:
    d = _sets(seed=7, n_images=1)[0]
    a = small_vocab.transform(d)
    assert score(a, a) == pytest.approx(1.0)
    x = BowVector(np.array([1, 3, 5], np.int32), np.array([0.2, 0.3, 0.5]))
    y = BowVector(np.array([0, 2, 4], np.int32), np.array([0.5, 0.25, 0.25]))
    assert score(x, y) == 0.0
    assert score_reference(x.dense(6), y.dense(6)) == pytest.approx(0.0)
    assert score(x, BowVector(np.zeros(0, np.int32), np.zeros(0))) == 0.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8), st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8))
def test_eq4_sparse_equals_literal_formula(wa: list[float], wb: list[float]) -> None:
    a, b = np.array(wa), np.array(wb)

    def sparse(v: np.ndarray) -> BowVector:
        ids = np.flatnonzero(v > 0).astype(np.int32)
        return BowVector(ids, v[ids] / v[ids].sum() if len(ids) else v[ids])

    s = score(sparse(a), sparse(b))
    assert s == pytest.approx(score_reference(a, b), abs=1e-9)
    assert -1e-12 <= s <= 1 + 1e-12
    assert s == pytest.approx(score(sparse(b), sparse(a)))


# ------------------------------------------------------------------------------------------- database


def test_inverted_index_matches_brute_force(small_vocab: Vocabulary) -> None:
    db = Database()
    vecs = [small_vocab.transform(d) for d in _sets(seed=11, n_images=8)]
    for v in vecs:
        db.add(v)
    q = small_vocab.transform(_sets(seed=12, n_images=1)[0])
    assert np.allclose(db.scores(q), db.scores_reference(q))
    res = db.query(vecs[3], max_results=3)
    assert res[0][0] == 3 and res[0][1] == pytest.approx(1.0)
    assert [e for e, _ in db.query(vecs[3], 8, exclude={3})] != [] and 3 not in dict(db.query(vecs[3], 8, {3}))


def test_grouped_matching_matches_reference() -> None:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (80, 32), dtype=np.uint8)
    b = np.concatenate([a[rng.permutation(80)[:50]] ^ np.uint8(5), rng.integers(0, 256, (30, 32), dtype=np.uint8)])
    ga, gb = rng.integers(0, 4, 80), rng.integers(0, 4, 80)
    for g in ((None, None), (ga, gb)):
        fast = match_descriptors(a, b, *g)
        ref = match_descriptors_reference(a, b, *g)
        assert np.array_equal(fast[np.lexsort(fast.T[::-1])], ref)
    assert len(match_descriptors(a, b)) == 50  # every planted copy (2 bits flipped) found, nothing else
