"""Speed measurements behind ``tsigl bench``; each returns a JSON-ready dict of figures and ratios."""
