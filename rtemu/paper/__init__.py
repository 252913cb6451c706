"""The paper's experiments reproduced: data gathering, identification, figures and claims.

Submodules: ``data`` (the measured records), ``claims`` (each claim a function of the data),
``tables`` (claims.json / claims.md), ``figures`` (Figs. 1-10), ``experiment`` (section 3).
"""
