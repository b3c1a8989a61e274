"""Files: datasets, model stores, images, atomic writes."""
