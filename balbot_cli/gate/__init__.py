"""The gate layer: requirement checks, baselines and what changed against them.

Pure functions over the JSON-ready result summaries of the pipeline (a baseline may
be an older config that is run again, a saved result, or a config at a git
revision); ``balbot check`` and the report read them.
"""
