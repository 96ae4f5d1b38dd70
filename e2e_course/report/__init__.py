"""What a person looks at: figures and the run's Markdown report (notebooks 03 and 04)."""
