"""Recorder node, named scenarios, launch file and scenario runner of the msbs graph."""
