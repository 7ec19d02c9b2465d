"""Reports: figures and comparison tables made from benchmark ``Results``."""
