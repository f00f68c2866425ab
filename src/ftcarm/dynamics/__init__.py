"""Rigid-body dynamics of an arm model: recursive tree kernels (RNEA, CRBA), spatial algebra, the
generic DH kernels."""
