"""The one closed loop and what takes part in it: drivers (who drives), backends (what is driven),
and the loop's observers for video (notebooks 01, 04 and 05)."""
