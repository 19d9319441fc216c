"""The paper's Table I (Patil et al.), for the benchmark scripts to print beside ours.

RRT time (s, mean of ten runs) and optimization time (s) for 1..6 channels per ribbon on the
Fig. 8 implant, one 3.5 GHz Intel i7 core, C++ and Bullet. Table I gives no objective values.
"""

PAPER_RRT = {1: 0.6, 2: 1.1, 3: 3.5, 4: 9.6, 5: 16.7, 6: 38.4}
PAPER_OPT = {1: 53.7, 2: 81.9, 3: 143.5, 4: 247.3, 5: 313.9, 6: 397.1}
