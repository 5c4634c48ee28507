MODULE ScanLinkMotion
  ! scanlink v1, command port 5000 (shared/protocols/abb-link.md), served by the motion task T_ROB1.
  !
  ! WRITTEN TO THE PROTOCOL, NOT YET RUN ON A CONTROLLER: never loaded on an IRC5 or in RobotStudio.
  ! See README.md for the options it needs, the task setup and the known gaps; lines marked VERIFY are
  ! the places most likely to need a fix on a real controller.
  !
  ! Moves run with \Conc, so this task keeps reading its socket while the robot moves: PING, GET_POSE,
  ! STATUS, CLOCK and STOP are answered during a move, a second move is refused -3, INFO is refused -3.
  ! A move ends with MOTION_DONE carrying the move's sequence number: 0 reached, -7 stopped, -8 failed.
  ! Stopping goes through an interrupt on the virtual output doScanLinkStop (pulsed by STOP on either
  ! port, or by a dropped link), whose trap does StopMove / ClearPath / StartMove.

  CONST num SL_COMMAND_PORT := 5000;
  ! Whole seconds the task waits in one SocketReceive before it looks at the move again.
  CONST num SL_POLL_S := 0.01;
  ! The robot's maximum TCP speed the controller accepts in MOVE_L, mm/s (IRB 4400: VERIFY per model).
  CONST num SL_MAX_TCP_SPEED := 2200;
  ! Joint-move completion: every joint within this of its target (degrees).
  CONST num SL_JOINT_TOLERANCE := 0.01;
  CONST string SL_MODULE := "scanlink-rapid 1";

  VAR socketdev sl_listener;
  VAR socketdev sl_client;
  VAR intnum sl_stop_int;
  VAR triggdata sl_done_trigger;

  VAR bool sl_move_is_joint := FALSE;
  VAR jointtarget sl_joint_target;
  VAR dnum sl_move_sequence := 0;
  VAR bool sl_move_stopped := FALSE;     ! set by the trap
  VAR bool sl_suppress_done := FALSE;    ! a dropped link stopped the move: no MOTION_DONE (abb-link.md)

  PROC main()
    ! Both tasks start their clocks together (ScanLinkCommon.sys).
    WaitSyncTask sl_sync_start, sl_task_list;
    SlClockStart;
    sl_moving := FALSE;
    sl_in_position := TRUE;
    sl_stop_request := FALSE;
    SetDO doScanLinkStop, 0;
    SetDO doScanLinkDone, 0;
    IDelete sl_stop_int;
    CONNECT sl_stop_int WITH SlStopTrap;
    ISignalDO doScanLinkStop, 1, sl_stop_int;
    SocketCreate sl_listener;
    SocketBind sl_listener, GetSysInfo(\LanIp), SL_COMMAND_PORT;  ! VERIFY: the address of the service or LAN port
    SocketListen sl_listener;
    WHILE TRUE DO
      SocketAccept sl_listener, sl_client \Time:=WAIT_MAX;
      SlServe;
      SocketClose sl_client;
    ENDWHILE
  ENDPROC

  ! Serves one client until it goes away.
  PROC SlServe()
    VAR rawbytes header;
    VAR rawbytes payload;
    VAR num type;
    VAR dnum sequence;
    VAR num payload_len;
    VAR num status;
    VAR bool got;
    WHILE TRUE DO
      got := SlReceiveOne(header, payload, type, sequence, payload_len, status);
      IF got THEN
        IF payload_len < 0 THEN
          ! Bad length or version: answer -1 with what the header said and close (cannot resynchronise).
          SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
          SlLinkDropped;
          RETURN;
        ENDIF
        IF status <> SL_OK THEN
          SlSendEmpty sl_client, type, sequence, status;
        ELSE
          SlHandle type, sequence, payload, payload_len;
        ENDIF
      ENDIF
      SlCheckMove;
    ENDWHILE
  ERROR
    IF ERRNO = ERR_SOCK_CLOSED THEN
      SlLinkDropped;
      RETURN;
    ENDIF
    RAISE;
  ENDPROC

  ! One frame within SL_POLL_S, or FALSE.
  FUNC bool SlReceiveOne(INOUT rawbytes header, INOUT rawbytes payload, INOUT num type, INOUT dnum sequence,
                         INOUT num payload_len, INOUT num status)
    status := SlReceive(sl_client, header, payload, type, sequence, payload_len, SL_POLL_S);
    RETURN TRUE;
  ERROR
    IF ERRNO = ERR_SOCK_TIMEOUT THEN
      ! VERIFY: a timeout between the header and its payload would lose sync; frames are sent whole by
      ! the client, so the payload follows the header at once.
      RETURN FALSE;
    ENDIF
    RAISE;
  ENDFUNC

  PROC SlHandle(num type, dnum sequence, rawbytes payload, num payload_len)
    VAR rawbytes frame;
    VAR robtarget pose;
    VAR jointtarget joints;
    TEST type
    CASE SL_PING:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSE
        SlSendEmpty sl_client, type, sequence, SL_OK;
      ENDIF
    CASE SL_INFO:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSEIF sl_moving THEN
        SlSendEmpty sl_client, type, sequence, SL_BUSY;
      ELSE
        SlSendInfo sequence;
      ENDIF
    CASE SL_GET_POSE:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSE
        SlHeader frame, type, sequence, SL_OK, 60;
        SlPackTime frame, 17;
        pose := CRobT(\Tool:=tool0 \WObj:=wobj0);
        joints := CJointT();
        SlPackPose frame, 25, pose;
        SlPackJoints frame, 53, joints;
        SocketSend sl_client \RawData:=frame;
      ENDIF
    CASE SL_STATUS:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSE
        SlHeader frame, type, sequence, SL_OK, 8;
        PackRawBytes NumToDnum(SlFlags()), frame, 17 \IntX:=UDINT;
        PackRawBytes sl_last_move_status, frame, 21 \IntX:=DINT;
        SocketSend sl_client \RawData:=frame;
      ENDIF
    CASE SL_CLOCK:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSE
        SlHeader frame, type, sequence, SL_OK, 8;
        SlPackTime frame, 17;
        SocketSend sl_client \RawData:=frame;
      ENDIF
    CASE SL_STOP:
      ! Answered first; the move (if any) then ends with MOTION_DONE -7 from SlCheckMove.
      SlSendEmpty sl_client, type, sequence, SL_OK;
      SetDO doScanLinkStop, 1;
    CASE SL_MOVE_L:
      SlMoveL sequence, payload, payload_len;
    CASE SL_MOVE_J:
      SlMoveJ sequence, payload, payload_len;
    DEFAULT:
      ! STREAM_START / STREAM_STOP belong to port 5001; anything else is unknown.
      SlSendEmpty sl_client, type, sequence, SL_UNKNOWN_TYPE;
    ENDTEST
  ENDPROC

  PROC SlSendInfo(dnum sequence)
    VAR rawbytes frame;
    VAR string text;
    text := "robot_type=" + GetSysInfo(\RobotType) + ";serial=" + GetSysInfo(\SerialNo) + ";robotware=" +
            GetSysInfo(\SWVersion) + ";module=" + SL_MODULE;
    SlHeader frame, SL_INFO, sequence, SL_OK, StrLen(text);
    PackRawBytes text, frame, 17 \ASCII;
    SocketSend sl_client \RawData:=frame;
  ENDPROC

  ! The state checks every move shares: busy, then motors and mode.
  FUNC num SlMoveState()
    IF sl_moving THEN
      RETURN SL_BUSY;
    ENDIF
    IF DOutput(DRV1MOTORON) = 0 OR OpMode() <> OP_AUTO THEN  ! VERIFY the motors-on output name
      RETURN SL_MOTORS_OFF;
    ENDIF
    RETURN SL_OK;
  ENDFUNC

  PROC SlMoveL(dnum sequence, rawbytes payload, num payload_len)
    VAR robtarget target;
    VAR jointtarget check;
    VAR num speed;
    VAR num norm;
    VAR num status;
    VAR speeddata move_speed;
    IF payload_len <> 32 THEN
      SlSendEmpty sl_client, SL_MOVE_L, sequence, SL_BAD_MESSAGE;
      RETURN;
    ENDIF
    target := CRobT(\Tool:=tool0 \WObj:=wobj0);  ! keeps the current configuration and external axes
    UnpackRawBytes payload, 1, target.trans.x \Float4;
    UnpackRawBytes payload, 5, target.trans.y \Float4;
    UnpackRawBytes payload, 9, target.trans.z \Float4;
    UnpackRawBytes payload, 13, target.rot.q1 \Float4;
    UnpackRawBytes payload, 17, target.rot.q2 \Float4;
    UnpackRawBytes payload, 21, target.rot.q3 \Float4;
    UnpackRawBytes payload, 25, target.rot.q4 \Float4;
    UnpackRawBytes payload, 29, speed \Float4;
    ! VERIFY: RAPID has no NaN test; a NaN fails every comparison, so the checks are written to fail then.
    norm := Sqrt(target.rot.q1 * target.rot.q1 + target.rot.q2 * target.rot.q2 +
                 target.rot.q3 * target.rot.q3 + target.rot.q4 * target.rot.q4);
    IF NOT (Abs(norm - 1) <= 0.001) OR NOT (speed > 0) THEN
      SlSendEmpty sl_client, SL_MOVE_L, sequence, SL_BAD_MESSAGE;
      RETURN;
    ENDIF
    status := SlMoveState();
    IF status <> SL_OK THEN
      SlSendEmpty sl_client, SL_MOVE_L, sequence, status;
      RETURN;
    ENDIF
    IF speed > SL_MAX_TCP_SPEED THEN
      SlSendEmpty sl_client, SL_MOVE_L, sequence, SL_LIMITS;
      RETURN;
    ENDIF
    ! Reachability of the end point; the straight path is checked by the controller as it plans and a
    ! path that is not reachable ends with MOTION_DONE -4 (VERIFY which error the \Conc move raises).
    status := SlCheckTarget(target);
    IF status <> SL_OK THEN
      SlSendEmpty sl_client, SL_MOVE_L, sequence, status;
      RETURN;
    ENDIF
    SlSendEmpty sl_client, SL_MOVE_L, sequence, SL_OK;
    move_speed := [speed, 500, 5000, 1000];
    sl_move_sequence := sequence;
    sl_move_is_joint := FALSE;
    sl_move_stopped := FALSE;
    sl_suppress_done := FALSE;
    sl_last_move_status := 0;
    sl_error := FALSE;
    sl_in_position := FALSE;
    sl_moving := TRUE;
    SetDO doScanLinkDone, 0;
    ! The trigger sets doScanLinkDone when the TCP is at the fine point (VERIFY: with a fine point the
    ! trigger at distance 0 fires once in position).
    TriggIO sl_done_trigger, 0 \DOp:=doScanLinkDone, 1;
    TriggL \Conc, target, move_speed, sl_done_trigger, fine, tool0 \WObj:=wobj0;
  ERROR
    SlMoveError;
  ENDPROC

  ! -4 for no inverse-kinematics solution, -5 for joint limits or the configured workspace.
  FUNC num SlCheckTarget(robtarget target)
    VAR jointtarget joints;
    joints := CalcJointT(target, tool0 \WObj:=wobj0);
    RETURN SL_OK;
  ERROR
    IF ERRNO = ERR_ROBLIMIT THEN
      RETURN SL_LIMITS;
    ELSEIF ERRNO = ERR_OUTSIDE_REACH THEN
      RETURN SL_UNREACHABLE;
    ENDIF
    RETURN SL_UNREACHABLE;
  ENDFUNC

  PROC SlMoveJ(dnum sequence, rawbytes payload, num payload_len)
    VAR jointtarget target;
    VAR num percent;
    VAR num status;
    IF payload_len <> 28 THEN
      SlSendEmpty sl_client, SL_MOVE_J, sequence, SL_BAD_MESSAGE;
      RETURN;
    ENDIF
    target := CJointT();
    UnpackRawBytes payload, 1, target.robax.rax_1 \Float4;
    UnpackRawBytes payload, 5, target.robax.rax_2 \Float4;
    UnpackRawBytes payload, 9, target.robax.rax_3 \Float4;
    UnpackRawBytes payload, 13, target.robax.rax_4 \Float4;
    UnpackRawBytes payload, 17, target.robax.rax_5 \Float4;
    UnpackRawBytes payload, 21, target.robax.rax_6 \Float4;
    UnpackRawBytes payload, 25, percent \Float4;
    IF NOT (percent > 0) OR percent > 100 THEN
      SlSendEmpty sl_client, SL_MOVE_J, sequence, SL_BAD_MESSAGE;
      RETURN;
    ENDIF
    status := SlMoveState();
    IF status <> SL_OK THEN
      SlSendEmpty sl_client, SL_MOVE_J, sequence, status;
      RETURN;
    ENDIF
    ! Joint limits: CalcRobT of the target raises ERR_ROBLIMIT outside them (VERIFY).
    status := SlCheckJoints(target);
    IF status <> SL_OK THEN
      SlSendEmpty sl_client, SL_MOVE_J, sequence, status;
      RETURN;
    ENDIF
    SlSendEmpty sl_client, SL_MOVE_J, sequence, SL_OK;
    sl_move_sequence := sequence;
    sl_move_is_joint := TRUE;
    sl_joint_target := target;
    sl_move_stopped := FALSE;
    sl_suppress_done := FALSE;
    sl_last_move_status := 0;
    sl_error := FALSE;
    sl_in_position := FALSE;
    sl_moving := TRUE;
    ! speed_percent of the maximum joint speed: vmax scaled by the velocity override of VelSet.
    VelSet percent, 7000;
    MoveAbsJ \Conc, target, vmax, fine, tool0;
  ERROR
    SlMoveError;
  ENDPROC

  FUNC num SlCheckJoints(jointtarget target)
    VAR robtarget pose;
    pose := CalcRobT(target, tool0 \WObj:=wobj0);
    RETURN SL_OK;
  ERROR
    RETURN SL_LIMITS;
  ENDFUNC

  ! Ends the move in progress when it is done or stopped.
  PROC SlCheckMove()
    IF NOT sl_moving THEN
      RETURN;
    ENDIF
    IF sl_move_stopped THEN
      sl_moving := FALSE;
      sl_last_move_status := SL_STOPPED;
      IF NOT sl_suppress_done THEN
        SlSendDone SL_STOPPED, 0;
      ENDIF
      RETURN;
    ENDIF
    IF SlMoveReached() THEN
      WaitRob \InPos;
      sl_moving := FALSE;
      sl_in_position := TRUE;
      VelSet 100, 7000;
      SlSendDone SL_OK, 0;
    ENDIF
  ENDPROC

  FUNC bool SlMoveReached()
    VAR jointtarget now;
    IF NOT sl_move_is_joint THEN
      RETURN DOutput(doScanLinkDone) = 1;
    ENDIF
    now := CJointT();
    RETURN Abs(now.robax.rax_1 - sl_joint_target.robax.rax_1) < SL_JOINT_TOLERANCE AND
           Abs(now.robax.rax_2 - sl_joint_target.robax.rax_2) < SL_JOINT_TOLERANCE AND
           Abs(now.robax.rax_3 - sl_joint_target.robax.rax_3) < SL_JOINT_TOLERANCE AND
           Abs(now.robax.rax_4 - sl_joint_target.robax.rax_4) < SL_JOINT_TOLERANCE AND
           Abs(now.robax.rax_5 - sl_joint_target.robax.rax_5) < SL_JOINT_TOLERANCE AND
           Abs(now.robax.rax_6 - sl_joint_target.robax.rax_6) < SL_JOINT_TOLERANCE;
  ENDFUNC

  ! MOTION_DONE: time and pose where the move ended; with -8 the RAPID error number follows.
  PROC SlSendDone(num status, num rapid_error)
    VAR rawbytes frame;
    VAR num length := 36;
    IF status = SL_CONTROLLER_ERROR THEN
      length := 40;
    ENDIF
    SlHeader frame, SL_MOTION_DONE, sl_move_sequence, status, length;
    SlPackTime frame, 17;
    SlPackPose frame, 25, CRobT(\Tool:=tool0 \WObj:=wobj0);
    IF status = SL_CONTROLLER_ERROR THEN
      PackRawBytes rapid_error, frame, 53 \IntX:=DINT;
    ENDIF
    SocketSend sl_client \RawData:=frame;
  ENDPROC

  ! A motion error of the move just started (VERIFY: which errors a \Conc move raises here, and whether
  ! some only stop the program instead).
  PROC SlMoveError()
    VAR num error_number;
    error_number := ERRNO;
    StopMove;
    ClearPath;
    StartMove;
    sl_moving := FALSE;
    sl_error := TRUE;
    sl_last_move_status := SL_CONTROLLER_ERROR;
    SlSendDone SL_CONTROLLER_ERROR, error_number;
  ENDPROC

  ! The link went away: a running move is stopped and its MOTION_DONE never sent (abb-link.md).
  PROC SlLinkDropped()
    IF sl_moving THEN
      sl_suppress_done := TRUE;
      SetDO doScanLinkStop, 1;
      WaitUntil NOT sl_moving OR sl_move_stopped \MaxTime:=2;
      sl_moving := FALSE;
      sl_last_move_status := SL_STOPPED;
    ENDIF
  ERROR
    IF ERRNO = ERR_WAIT_MAXTIME THEN
      TRYNEXT;
    ENDIF
  ENDPROC

  TRAP SlStopTrap
    ! Pulsed by STOP on either port or by a dropped link (the stream task sets sl_stop_request and
    ! the output; a drop there also sets sl_suppress_done through sl_stop_request = TRUE with the link
    ! gone: see ScanLinkStream.mod).
    StopMove;
    ClearPath;
    StartMove;
    IF sl_moving THEN
      sl_move_stopped := TRUE;
      IF sl_stop_request THEN
        ! A drop of the stream link: no MOTION_DONE.
        sl_suppress_done := sl_stream_dropped;
      ENDIF
    ENDIF
    sl_stop_request := FALSE;
    SetDO doScanLinkStop, 0;
  ENDTRAP
ENDMODULE
