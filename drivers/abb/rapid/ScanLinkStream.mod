MODULE ScanLinkStream
  ! scanlink v1, stream port 5001 (shared/protocols/abb-link.md), served by the semistatic background task
  ! T_SCANLINK (RobotWare option 623-1 Multitasking): PING, STOP, STREAM_START, STREAM_STOP, and the
  ! POSE_SAMPLE stream of T_ROB1's flange pose, joints and flags. This task never moves the robot, so a
  ! STOP here gets through while the motion task is busy.
  !
  ! WRITTEN TO THE PROTOCOL, NOT YET RUN ON A CONTROLLER: never loaded on an IRC5 or in RobotStudio.
  ! See README.md; lines marked VERIFY are the places most likely to need a fix on a real controller.

  CONST num SL_STREAM_PORT := 5001;
  CONST num SL_MIN_PERIOD_MS := 4;
  ! While not streaming, how long one SocketReceive waits.
  CONST num SL_IDLE_POLL_S := 0.05;

  VAR socketdev sl_listener;
  VAR socketdev sl_client;
  VAR num sl_period_s := 0;          ! 0: not streaming
  VAR dnum sl_sample_count := 0;
  VAR clock sl_period_clock;

  PROC main()
    WaitSyncTask sl_sync_start, sl_task_list;
    SlClockStart;
    SocketCreate sl_listener;
    SocketBind sl_listener, GetSysInfo(\LanIp), SL_STREAM_PORT;  ! VERIFY the address, as in ScanLinkMotion
    SocketListen sl_listener;
    WHILE TRUE DO
      SocketAccept sl_listener, sl_client \Time:=WAIT_MAX;
      sl_period_s := 0;
      SlServe;
      SocketClose sl_client;
    ENDWHILE
  ENDPROC

  PROC SlServe()
    VAR rawbytes header;
    VAR rawbytes payload;
    VAR num type;
    VAR dnum sequence;
    VAR num payload_len;
    VAR num status;
    WHILE TRUE DO
      IF SlReceiveOne(header, payload, type, sequence, payload_len, status) THEN
        IF payload_len < 0 THEN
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
      IF sl_period_s > 0 AND ClkRead(sl_period_clock \HighRes) >= sl_period_s THEN
        ! VERIFY the achievable period: the pose is read (time first, then pose) as late as possible.
        ClkReset sl_period_clock;
        ClkStart sl_period_clock;
        SlSendSample;
      ENDIF
    ENDWHILE
  ERROR
    IF ERRNO = ERR_SOCK_CLOSED THEN
      SlLinkDropped;
      RETURN;
    ENDIF
    RAISE;
  ENDPROC

  ! One frame, waiting at most until the next sample is due; FALSE when none came.
  FUNC bool SlReceiveOne(INOUT rawbytes header, INOUT rawbytes payload, INOUT num type, INOUT dnum sequence,
                         INOUT num payload_len, INOUT num status)
    VAR num wait_s := SL_IDLE_POLL_S;
    IF sl_period_s > 0 THEN
      wait_s := sl_period_s - ClkRead(sl_period_clock \HighRes);
      IF wait_s < 0.001 THEN
        RETURN FALSE;
      ENDIF
    ENDIF
    status := SlReceive(sl_client, header, payload, type, sequence, payload_len, wait_s);
    RETURN TRUE;
  ERROR
    IF ERRNO = ERR_SOCK_TIMEOUT THEN
      RETURN FALSE;
    ENDIF
    RAISE;
  ENDFUNC

  PROC SlHandle(num type, dnum sequence, rawbytes payload, num payload_len)
    VAR dnum period_ms;
    TEST type
    CASE SL_PING:
      IF payload_len <> 0 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
      ELSE
        SlSendEmpty sl_client, type, sequence, SL_OK;
      ENDIF
    CASE SL_STOP:
      ! Answered first; the motion task's trap stops the move and sends its MOTION_DONE -7.
      SlSendEmpty sl_client, type, sequence, SL_OK;
      sl_stream_dropped := FALSE;
      sl_stop_request := TRUE;
      SetDO doScanLinkStop, 1;
    CASE SL_STREAM_START:
      IF payload_len <> 4 THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
        RETURN;
      ENDIF
      UnpackRawBytes payload, 1, period_ms \IntX:=UDINT;
      IF period_ms < SL_MIN_PERIOD_MS THEN
        SlSendEmpty sl_client, type, sequence, SL_BAD_MESSAGE;
        RETURN;
      ENDIF
      SlSendEmpty sl_client, type, sequence, SL_OK;
      ! A new period restarts the sample count (abb-link.md).
      sl_period_s := DnumToNum(period_ms) / 1000;
      sl_sample_count := 0;
      ClkReset sl_period_clock;
      ClkStart sl_period_clock;
      SlSendSample;
    CASE SL_STREAM_STOP:
      SlSendEmpty sl_client, type, sequence, SL_OK;
      sl_period_s := 0;
    DEFAULT:
      SlSendEmpty sl_client, type, sequence, SL_UNKNOWN_TYPE;
    ENDTEST
  ENDPROC

  ! POSE_SAMPLE: time (when the pose was read), T_ROB1's flange in wobj0, joints, flags.
  PROC SlSendSample()
    VAR rawbytes frame;
    VAR robtarget pose;
    VAR jointtarget joints;
    SlHeader frame, SL_POSE_SAMPLE, sl_sample_count, SL_OK, 64;
    SlPackTime frame, 17;
    pose := CRobT(\TaskName:="T_ROB1" \Tool:=tool0 \WObj:=wobj0);
    joints := CJointT(\TaskName:="T_ROB1");
    SlPackPose frame, 25, pose;
    SlPackJoints frame, 53, joints;
    PackRawBytes NumToDnum(SlFlags()), frame, 77 \IntX:=UDINT;
    SocketSend sl_client \RawData:=frame;
    sl_sample_count := sl_sample_count + 1;
    IF sl_sample_count > 4294967295 THEN
      sl_sample_count := 0;
    ENDIF
  ENDPROC

  ! The stream link went away while a move runs: the move is stopped and its MOTION_DONE never sent.
  PROC SlLinkDropped()
    sl_period_s := 0;
    IF sl_moving THEN
      sl_stream_dropped := TRUE;
      sl_stop_request := TRUE;
      SetDO doScanLinkStop, 1;
    ENDIF
  ENDPROC
ENDMODULE
