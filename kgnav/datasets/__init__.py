"""Dataset readers below the environments: VLN annotations, object placements, predictions."""
