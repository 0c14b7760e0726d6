"""The simulator layer: the tricycle vehicle (eq. 6-7), the pymunk world, plane geometry and the sensors."""
