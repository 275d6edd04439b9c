"""kgnav."""
