"""Files a run leaves behind: the run folder and what is rebuilt from it."""
