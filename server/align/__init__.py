"""Global alignment of pairwise pointmaps (Eq. 10), the pycolmap route, fusion, and the align API."""
