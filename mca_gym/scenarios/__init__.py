"""The scenario layer: the scenario schemas and the seeded layout generators with their fixed suites."""
