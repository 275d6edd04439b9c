"""Training loops: imitation, auxiliary losses with a curriculum, hierarchical TD actor-critic."""
