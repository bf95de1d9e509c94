"""Report: figures (matplotlib imported lazily), HTML pages and output folders."""
