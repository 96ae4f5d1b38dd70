"""Checks for the notebooks' exercises: ``check_*`` functions, one module per notebook.

Each takes the learner's answer, prints whether it is right (with a hint when it is not) and
returns True or False; none raises on a wrong or missing answer, so a notebook runs from top
to bottom before any exercise is done. Notebook 05's are in :mod:`e2e_course.exercises.gta`.
"""
