"""``animbake attach``: outfits, helmets and lower-detail bodies on one skeleton."""
