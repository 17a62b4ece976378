"""The pure core: the model and algorithms of Sec. 4-5 and 6.4, no I/O, no routing.

``errors``
    The one exception tree (:class:`SmoresError` -> input / planning / execution).
``geometry``, ``model``
    Faces and frames (Eq. 2's transforms); frozen dataclasses of topologies,
    poses, unfoldings, assignments, actions, groups and plans.
``separation``
    The signed separation of two modules' square bodies (the safety contract's geometry).
``validation``
    Definition 1, the faces and the floor.
``root_search``, ``unfolding``
    Algorithm 1 (the root tau, Eq. 1) and the unfolding onto the plane (Eq. 2).
``assignment``, ``sequencing``
    The root module m_tau (Eq. 3) and Kuhn-Munkres; Algorithm 2's groups and
    the helping modules of LEFT/RIGHT docks.
``mapping``
    The reconfiguration mapping f: V_i -> V_g that keeps the most connections (Sec. 6.4).
``dofs``, ``posture``, ``statics``
    The module's four DOFs, mass and limits (Sec. 3); forward kinematics of a topology in 3D; a posture's
    collisions, floor contacts, stability and static loads (issue 18's working pose).
``deployment``
    The deploy phase: joint trajectories from the flat assembly to the working pose (issue 18).
"""

from smores_cli._exports import lazy_exports

_NAMES = {
    **dict.fromkeys(["SmoresError", "InputError", "PlanningError", "ExecutionError"], "errors"),
    **dict.fromkeys(["Face", "FACE_QUARTER", "QUARTER_DIR", "parse_face", "face_names", "child_offset", "wrap_angle",
                     "compose", "relative", "nearest_heading", "point_path_distance", "segment_gaps", "fit_rigid",
                     "frame_onto", "ACCEPT_NORMAL", "ACCEPT_PARALLEL", "ACCEPT_ANGLE", "face_gap", "mates"], "geometry"),
    **dict.fromkeys(["ModuleId", "id_key", "sorted_ids", "connection_key", "Connection", "Topology", "Poses", "Floor",
                     "RootedTree", "Unfolding", "Assignment", "Action", "Group", "Kinematics", "ScheduledAction",
                     "Choreography", "Plan", "SCHEDULES"], "model"),
    **dict.fromkeys(["square_separation", "box_separation", "point_speed", "Segments", "lowest_separations", "RESOLUTION", "SLACK",
                     "tracks_clear"], "separation"),
    **dict.fromkeys(["validate", "check_structure", "check_floor", "check_poses", "check_id", "check_kinematics",
                     "check_joints", "check_plan_inputs", "check_plan_references", "check_targets", "check_initial_connections",
                     "overlapping", "MAX_ID_BYTES", "MAX_FLOOR_EXTENT", "MAX_MANOEUVRE_STEPS"], "validation"),
    **dict.fromkeys(["find_root", "connector_counts", "rooted_tree"], "root_search"),
    **dict.fromkeys(["unfold"], "unfolding"),
    **dict.fromkeys(["assign", "root_module"], "assignment"),
    **dict.fromkeys(["sequence"], "sequencing"),
    **dict.fromkeys(["Mapping", "best_mapping"], "mapping"),
    **dict.fromkeys(["Dof", "JointAngles", "ModuleModel", "SMORES_EP", "GRAVITY", "TILT_LIMIT", "DOF_OF_FACE",
                     "face_transform", "joint_axis", "mate_transform"], "dofs"),
    **dict.fromkeys(["Posture", "forward_kinematics", "joint_angles"], "posture"),
    **dict.fromkeys(["WorkingPose", "working_pose", "static_loads", "self_collisions", "box_penetration",
                     "ground_reactions", "support_margin", "settle", "housings", "floor_contacts", "below_floor", "clamp_at",
                     "JointLoad", "ConnectionLoad", "Collision", "load_ratio", "overload_text",
                     "COLLISION_TOLERANCE", "CONTACT_TOLERANCE"], "statics"),
    **dict.fromkeys(["Deployment", "JOINT_SPEED", "STEP", "angles_at", "joint_angles_at", "moving_joints",
                     "plan_deployment",
                     "posture_problem", "stagings"], "deployment"),
}
__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
