#!/usr/bin/python3
"""Loads facerig's FaceScape-format bilinear model with numpy the way the FaceScape toolkit's
`facescape_bm` loader does (every key it reads, its residual conversion, its gen_full formula) and
checks that it reproduces the reference meshes bilinear_model_test wrote.

usage: facescape_npz_check.py MODEL.npz REFERENCE.npz
"""
import sys

import numpy as np

LOADER_KEYS = ["shape_bm_core", "color_bm_core", "color_bm_mean", "fv_indices", "ft_indices",
               "fv_indices_front", "ft_indices_front", "vc_dict_front", "v_indices_front", "vert_num",
               "face_num", "frontal_vert_num", "frontal_face_num", "texcoords", "facial_mask", "sym_dict",
               "lm_list_v16", "vert_10to16_dict", "vert_16to10_dict", "id_mean", "id_var"]


def fail(msg):
    print("facescape_npz_check: FAIL:", msg)
    sys.exit(1)


def main():
    bm = np.load(sys.argv[1], allow_pickle=True)
    missing = [k for k in LOADER_KEYS if k not in bm.files]
    if missing:
        fail("keys the loader reads are missing: %s" % missing)
    m = {k: bm[k] for k in LOADER_KEYS}
    core = m["shape_bm_core"]
    V = int(m["vert_num"])
    if core.ndim != 3 or core.shape[0] != 3 * V or core.shape[1] != 52:
        fail("shape_bm_core is %s, expected (3V=%d, 52, K)" % (core.shape, 3 * V))
    # The loader's residual form.
    sub = np.stack((core[:, 0, :],) * core.shape[1], 1)
    res = core - sub
    res[:, 0, :] = core[:, 0, :]
    # Topology keys: 1-based faces in range, the front consistent.
    fv, ft, tc = m["fv_indices"], m["ft_indices"], m["texcoords"]
    if fv.shape != (int(m["face_num"]), 3) or fv.min() != 1 or fv.max() > V:
        fail("fv_indices not 1-based faces over %d vertices" % V)
    if ft.shape != fv.shape or ft.min() < 1 or ft.max() > len(tc):
        fail("ft_indices not 1-based into texcoords")
    nf = int(m["frontal_vert_num"])
    if len(m["v_indices_front"]) != nf or m["fv_indices_front"].max() > nf or m["fv_indices_front"].min() < 1:
        fail("frontal keys inconsistent")
    if m["fv_indices_front"].shape[0] != int(m["frontal_face_num"]):
        fail("frontal_face_num does not match fv_indices_front")
    sym = m["sym_dict"]
    if len(sym) != V or np.mean(sym[sym] == np.arange(V)) < 0.9:
        fail("sym_dict is not (mostly) an involution")
    if m["facial_mask"].ndim != 2 or m["facial_mask"].max() != 255:
        fail("facial_mask is not a UV mask")
    if len(m["lm_list_v16"]) != 68:
        fail("lm_list_v16 does not hold 68 landmarks")
    # The colour model the loader's way (gen_face_color: mean + core . vc, per vertex / 255, then its
    # channel swap [2, 1, 0] to RGB) against the reference subjects' own colours.
    ref = np.load(sys.argv[2])
    ccore, cmean = m["color_bm_core"], m["color_bm_mean"]
    if cmean.shape != (3 * V,) or ccore.ndim != 2 or ccore.shape[0] != 3 * V:
        fail("colour model of the wrong size: mean %s, core %s" % (cmean.shape, ccore.shape))
    colour_worst = 0.0
    if "colours_rgb" in ref.files:
        cw = bm["color_weights"]
        if cw.shape[1] != ccore.shape[1]:
            fail("color_weights has %d columns, color_bm_core %d" % (cw.shape[1], ccore.shape[1]))
        for j, want, ok in zip(ref["colour_j"], ref["colours_rgb"], ref["colour_valid"]):
            vc = (cmean + ccore.dot(cw[j])).reshape((-1, 3)) / 255
            rgb = vc[:, [2, 1, 0]] * 255
            err = float(np.abs(rgb - want)[ok == 1].max())
            colour_worst = max(colour_worst, err)
            if err > 0.02:
                fail("colour subject %d: max error %.4g of 255 (channel order?)" % (j, err))
    # gen_full against the references.
    idw = bm["id_weights"]
    worst = 0.0
    for n, e, verts in zip(ref["n"], ref["e"], ref["verts"]):
        exp = np.zeros(52)
        exp[0] = 1
        if e > 0:
            exp[e] = 1
        v = res.dot(idw[n]).dot(exp).reshape((-1, 3))
        err = float(np.abs(v - verts).max())
        worst = max(worst, err)
        if err > 2e-3:
            fail("subject %d expression %d: max error %.4g mm" % (n, e, err))
    print("facescape_npz_check: OK: %d keys, core %s, %d reference meshes within %.2g mm, colour core %s, "
          "reference colours within %.2g" % (len(LOADER_KEYS), core.shape, len(ref["n"]), worst, ccore.shape,
                                             colour_worst))


if __name__ == "__main__":
    main()
