"""animbake batch."""
