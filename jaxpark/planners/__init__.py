"""Classical planners: Reeds-Shepp curves and Hybrid A*."""
