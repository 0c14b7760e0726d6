"""The task layer: sequential waypoints (Algorithm 1, eq. 14), formation (eq. 15-21) and platoon, and the observation layout."""
