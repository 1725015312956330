"""crushgen: DEM crushing of single rock grains with Weibull bond strength."""

__version__ = "0.1.0"
