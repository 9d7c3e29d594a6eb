"""The presentation layer: figures (matplotlib), the HTML report (Jinja2), and the
gate's terminal, JUnit and Markdown outputs.

Only the CLI imports these modules; they read results and never compute a figure of
merit of their own. Modules are imported on demand (matplotlib is slow to load).
"""
