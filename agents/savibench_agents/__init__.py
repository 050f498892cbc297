"""savibench's reference agents, registered as plugins in the ``savibench.agents`` entry-point group."""
