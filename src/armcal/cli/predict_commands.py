"""`armcal predict`: probe positions from joints with a calibration file, or with an exported
MJCF/URDF (its kinematics and joint map; a carried calibration's error terms)."""

from __future__ import annotations

import sys

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.calibration import Calibration, read_calibration
from armcal.calib.io.joints import read_joints_csv, write_tips_csv
from armcal.models.export.reader import is_exported, read_exported

from .checks import check_outputs

#: no arm reaches farther than this [m]
MAX_TIP_M = 1e3

#: relative tolerance for "positive semi-definite" (rounding of a pseudo-inverse)
PSD_RTOL = 1e-9


def check_covariance(cov: np.ndarray, source: str) -> None:
    """A covariance matrix must be symmetric positive semi-definite (it is a pseudo-inverse
    on the identifiable subspace, so zero eigenvalues are legitimate); else ArmcalError."""
    scale = float(np.max(np.abs(cov))) if cov.size else 0.0
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=PSD_RTOL * scale):
        raise ArmcalError(f"{source}: covariance.matrix is not symmetric: the file is damaged "
                          "or was edited, no meaningful uncertainty can be given")
    w = np.linalg.eigvalsh(0.5 * (cov + cov.T))
    if w.size and w[0] < -PSD_RTOL * max(abs(w[-1]), abs(w[0])):
        raise ArmcalError(f"{source}: covariance.matrix is not positive semi-definite "
                          f"(eigenvalue {w[0]:.3g}): the file is damaged or was edited, no "
                          "meaningful uncertainty can be given")


def cmd_predict(args) -> int:
    check_outputs({"--calibration": args.calibration, "JOINTS": args.joints,
                   "--arm": getattr(args, "arm", None)}, {"--out": args.out})
    if args.arm is not None or (args.calibration is not None and
                                not is_exported(args.calibration) and _records_arm(args)):
        return predict_arm(args)
    if args.calibration is None:
        raise ArmcalError("predict: give --calibration CAL.json (or --arm ARM for an arm's "
                          "nominal geometry)")
    if is_exported(args.calibration):
        return predict_exported(args)
    cal = read_calibration(args.calibration)
    joints, forces = read_joints_csv(args.joints, forces=True)  # no columns: zero force
    tips, sigma = predict_tips(cal, joints, forces, args.calibration, args.uncertainty)
    write_tips_csv(args.out, tips, sigma)
    say_frame(cal, args.uncertainty)
    return _summary(args, len(tips), cal.model.name, sigma is not None)


def _summary(args, n: int, model: str, sigma: bool) -> int:
    """The one line `predict` prints on success (stderr); exit status 0."""
    print(f"armcal predict: {n} probe positions of {args.joints} with {model} -> {args.out}"
          + (" (with per-tip standard deviations)" if sigma else ""), file=sys.stderr)
    return 0


def _records_arm(args) -> bool:
    from armcal.calib.io.calibration import recorded_arm
    from armcal.calib.io.jsonfile import read_json

    return recorded_arm(read_json(args.calibration), args.calibration) is not None


def predict_arm(args) -> int:
    """``predict --arm ARM [--calibration CAL.json | ARM.urdf | ARM.xml]``: the arm's nominal
    geometry, a calibration of it, or a calibrated URDF/MJCF of the same chain (its own
    joint origins)."""
    from armcal.calib import get_model
    from armcal.cli.arms import arm_for_calibration, arm_of

    if args.calibration is not None and is_exported(args.calibration):
        arm = arm_of(args, quiet=True)
        other = _calibrated_arm(args, arm)
        joints = read_joints_csv(args.joints, arm=arm)
        write_tips_csv(args.out, _checked(other.tips(joints), args.calibration))
        return _summary(args, len(joints), "the exported chain", False)
    if args.calibration is None:
        arm = arm_of(args)
        joints = read_joints_csv(args.joints, arm=arm)
        model = get_model("rpy", arm)
        write_tips_csv(args.out, _checked(model.tips(model.nominal_params, joints), args.arm))
        return _summary(args, len(joints), f"{args.arm}'s nominal geometry", False)
    arm = arm_for_calibration(args, args.calibration)
    cal = read_calibration(args.calibration, arm)
    joints, forces = read_joints_csv(args.joints, forces=True, arm=arm)
    tips, sigma = predict_tips(cal, joints, forces, args.calibration, args.uncertainty, arm)
    write_tips_csv(args.out, tips, sigma)
    say_frame(cal, args.uncertainty)
    return _summary(args, len(tips), cal.model.name, sigma is not None)


def _calibrated_arm(args, arm):
    """The arm of a calibrated URDF/MJCF given as --calibration: the same joints (names,
    kinds, order) as --arm's chain, to the same tool link unless --tool-link names another."""
    from armcal.models.arms import load_arm

    if args.uncertainty:
        raise ArmcalError(f"{args.calibration}: a URDF/MJCF carries no covariance; "
                          "--uncertainty needs the calibration JSON")
    other = load_arm(args.calibration, args.tool_link or arm.tool_link)
    if other.joint_names != arm.joint_names or other.joint_kinds != arm.joint_kinds:
        raise ArmcalError(f"{args.calibration}: its chain ({', '.join(other.joint_names)}) is "
                          f"not that of --arm {args.arm} ({', '.join(arm.joint_names)})")
    return other


def _checked(tips, source: str):
    if not np.all(np.isfinite(tips)) or np.max(np.abs(tips)) > MAX_TIP_M:
        raise ArmcalError(f"{source}: its parameters put the probe beyond {MAX_TIP_M:g} m")
    return tips


def predict_tips(cal: Calibration, joints, forces, source: str, uncertainty: bool = False,
                 arm=None):
    """(tips (N, 3) [m], their standard deviations (N, 3) [m] or None) of calibration ``cal``
    at ``joints`` (N, 4) under the probe ``forces`` (N, 3) [N] (a compliance term uses them;
    other models do not see the load). The tips are in the calibration's frame (its
    ``frame`` record); the standard deviations are those of tips in that frame: relative
    (after the best rigid alignment over the reference workspace) when the data leave the
    frame defined only up to a rigid motion, absolute otherwise (docs/calibration.md, "The
    calibration frame"). ``arm``: the arm of a file without a frame record (its ranges)."""
    kw = {}
    if cal.model.compliance:
        kw["forces"] = forces
    elif np.any(forces):
        print(f"armcal predict: note: {cal.model.name} has no compliance term; the probe "
              "force columns of the joints file are not used", file=sys.stderr)
    sigma = None
    tips = cal.model.tips(cal.params, joints, **kw)
    if uncertainty:
        if cal.covariance is None:
            raise ArmcalError(f"{source}: no covariance stored; --uncertainty needs "
                              "a calibration written by armcal calibrate")
        check_covariance(cal.covariance, source)
        sigma = frame_sigma(cal, joints, kw.get("forces"), source, arm)
    if not np.all(np.isfinite(tips)) or np.max(np.abs(tips)) > MAX_TIP_M:
        raise ArmcalError(f"{source}: its parameters put the probe beyond {MAX_TIP_M:g} m: "
                          "not a calibration of an arm (damaged or edited?)")
    return tips, sigma


def frame_sigma(cal: Calibration, joints, forces, source: str, arm=None) -> np.ndarray:
    """(N, 3) [m] per-axis standard deviations of the tips at ``joints`` in the calibration
    frame, from the parameter covariance alone (the given joints are taken as read)."""
    from armcal.calib.analysis.points import aligned_covariances, reference_joints
    from armcal.calib.analysis.summary import frame_is_relative, reference_ranges

    frame = cal.extra.get("frame") or {}
    ref = None
    if frame_is_relative(frame):
        kinds = cal.model.joint_kinds
        ranges = (reference_ranges(frame, kinds, source) if frame else
                  (arm.ranges if arm is not None else _builtin_ranges()))
        ref = reference_joints(ranges)
    C = aligned_covariances(cal.model, cal.params, cal.covariance, joints, ref, forces=forces)
    var = np.einsum("nii->ni", C)
    scale = np.max(np.abs(C), axis=(1, 2))[:, None]
    if np.any(var < -PSD_RTOL * scale - 1e-300):
        raise ArmcalError(f"{source}: the covariance gives negative tip variances: no "
                          "meaningful uncertainty can be given")
    return np.sqrt(np.maximum(var, 0.0))


def _builtin_ranges():
    from armcal.models import joint_ranges

    return joint_ranges()


def say_frame(cal: Calibration, uncertainty: bool) -> None:
    """Print which frame the tips are in (and what the standard deviations are of)."""
    from armcal.calib.analysis.summary import frame_is_relative, frame_sentence

    frame = cal.extra.get("frame") or {}
    line = frame_sentence(frame)
    if uncertainty:
        line += ("; the standard deviations are relative (of the error left after the best "
                 "rigid alignment onto the true arm over the reference workspace)"
                 if frame_is_relative(frame) else "; the standard deviations are absolute")
    print(f"armcal predict: {line}", file=sys.stderr)


def predict_exported(args) -> int:
    """``armcal predict --calibration ARM.xml|ARM.urdf``: tips from the file's kinematics with
    its joint map; names on stderr the carried terms the file's kinematics does not apply."""
    arm = read_exported(args.calibration)
    if args.uncertainty:
        raise ArmcalError(f"{args.calibration}: an exported model carries no covariance; "
                          "--uncertainty needs the calibration JSON")
    cal = arm.calibration()
    if cal is not None:  # error terms: the carried calibration, checked against the file
        return _predict_with_terms(args, arm, cal)
    joints = read_joints_csv(args.joints)
    write_tips_csv(args.out, arm.tips(joints))
    extra = arm.carried_terms()
    if extra:
        print(f"armcal predict: warning: {args.calibration} carries {', '.join(extra)} "
              "(read back verbatim; predict applies the file's kinematics and joint map "
              f"gain {' '.join(f'{g:.17g}' for g in arm.gain)})", file=sys.stderr)
    return _summary(args, len(joints), f"the kinematics of {args.calibration}", False)


def _predict_with_terms(args, arm, cal) -> int:
    """Tips of the carried calibration (its terms applied, the joints file's probe force for
    a compliance term), after checking that the file's own kinematics is its geometry."""
    joints, forces = read_joints_csv(args.joints, forces=True)
    base = cal.model.base
    gap = np.max(np.abs(arm.tips(joints) - base.tips(cal.params[: cal.model.n_base], joints)))
    if not gap <= 1e-12:  # 1e-9 mm
        raise ArmcalError(f"{args.calibration}: the carried calibration does not match the "
                          f"file's kinematics ({gap * 1e3:.3g} mm apart): the file was edited")
    write_tips_csv(args.out, predict_tips(cal, joints, forces, args.calibration)[0])
    print(f"armcal predict: {args.calibration}: model {cal.model.name}, its terms applied from "
          "the carried calibration", file=sys.stderr)
    return _summary(args, len(joints), cal.model.name, False)
