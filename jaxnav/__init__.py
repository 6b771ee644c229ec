"""jaxnav: UAV navigation among irregular obstacles, and TAO-TD3, in JAX."""
