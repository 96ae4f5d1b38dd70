"""Checks for the notebooks' exercises: ``check_*`` functions, one module per notebook.

Each takes the learner's answer, prints whether it is right (with a hint when it is not) and
returns True or False; none raises on a wrong or missing answer, so a notebook runs from top
to bottom before any exercise is done. Modules: ``overview`` (00), ``collect`` (01 and the appendix 07), ``balance``
(02), ``train`` (03), ``drive`` (04), ``gta`` (05), ``saliency`` (06).
"""
