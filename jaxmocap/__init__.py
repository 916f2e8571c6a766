"""jaxmocap."""
