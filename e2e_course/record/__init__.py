"""Recording datasets: the scripted expert (``collect``), a person on a pad or the keyboard, and the
recorder observer that writes what the loop sees (notebooks 01 and 05)."""
