"""Learned operators more than one system shares (torch), and the run folder's weights.

- :mod:`kgnav.nn.knowledge_gcn`: graph convolution over a knowledge graph (ConceptNet, the detector classes'
  internal graph).
- :mod:`kgnav.nn.checkpoint`: ``weights.safetensors`` / ``state.pt`` of a run folder, written atomically.

A system's own networks live in its folder (``kgnav/systems/<name>/model.py``); lower layers never import
this package, and it never imports a system.
"""
