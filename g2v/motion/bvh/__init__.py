"""BVH motion files: the skeleton (HIERARCHY) and per-frame channel values (MOTION), read and written.

One module a job; import each name from the module that defines it:
- types.py    Joint, Skeleton, Motion: what a file holds, and its channels as rotations
- values.py   values_from_rotations: rotations back into channel values, for writing
- read.py     read_bvh, parse_bvh_text: the entry points, and which values parser runs
- header.py   the HIERARCHY and the Frames: / Frame Time: lines
- fast.py     the numeric block by pyarrow's CSV reader, in pieces
- careful.py  the numeric block line by line, raising the first problem
- source.py   the bytes the parsers read (memory-mapped where the OS allows)
- write.py    write_bvh

Nothing is imported here, so a module that needs only the types does not pull in the readers (nor their
source into its stage's key).
"""
