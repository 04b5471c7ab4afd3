"""The beyond-the-paper page (detectors, scaling) from the stored runs of its campaigns:
read, stats, plots, markdown, sections, and page (its entry)."""
