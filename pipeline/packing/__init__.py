"""Packers: penetrable (Boolean model at an exact fraction) and impenetrable (DEM)."""
