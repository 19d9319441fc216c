"""Evaluation of plans: tumour coverage by the dwell points (:mod:`.coverage`, paper
Sec. VII-B) and the single-channel baseline of Garg et al. it is compared with
(:mod:`.baseline`, Sec. VII-A). Lengths are millimetres."""
