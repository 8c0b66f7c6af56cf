"""The swarm's parts (vehicle, radio, agent, hub): each a sans-I/O core, an I/O loop and a process,
with the clocks and the daemon skeleton they share (docs/architecture.md §3)."""
