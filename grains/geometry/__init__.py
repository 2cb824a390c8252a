"""Geometry that only the grain implementations use: the embryo's spherical mesh, its graph Laplacian,
and the ellipsoid of a grain's principal lengths."""
