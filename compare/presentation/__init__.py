"""How it is shown: the report's pages and figures, table formats, and the CSV / OMPL exports.
"""
