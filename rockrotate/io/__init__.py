"""File input and output at the edge: images, experiment folders, atomic writers."""
