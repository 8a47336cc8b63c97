"""Figures, the HTML report and video, all made from run folders."""
