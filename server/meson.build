# specl2d
