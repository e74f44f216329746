# (test executables of libmatch targets are added here by their owners)
