#!/usr/bin/python3
"""A stepper drive served by pymodbus (Debian's python3-pymodbus), the third-party Modbus peer of the axis
driver's tests. It holds the registers of modbus-axis.md's default profile (Leadshine-style "PR0 immediate
trigger", every 32-bit value high word first) and runs a small motion model: trapezoidal moves at the
commanded rpm and ramps, a start that shows only at the next tick (so the old "done" bit is still set right
after a trigger), homing, set-zero, quick stop, alarms and alarm clearing (which loses "homed").

Back door for fault tests (not part of the profile): writing 0x7000 raises that alarm code; writing N to
0x7001 answers the next N requests with exception 0x02 (illegal data address).

Usage: pymodbus_axis_server.py (--tcp-port-file FILE [--tcp-port N] | --rtu DEVICE) [--ppr N] [--start-delay-ms MS]
"""
import argparse
import asyncio
import logging
import math
import os
import time

from pymodbus.datastore import ModbusSequentialDataBlock, ModbusServerContext, ModbusSlaveContext
from pymodbus.server.async_io import ModbusSerialServer, ModbusTcpServer
from pymodbus.transaction import ModbusRtuFramer, ModbusSocketFramer

PPR, MODE, TARGET, VELOCITY, ACCEL, DECEL = 0x0000, 0x6200, 0x6201, 0x6203, 0x6204, 0x6205
COMMAND, FEEDBACK, STATUS, ALARM, CONTROL = 0x6002, 0x1014, 0x1003, 0x2203, 0x1801
INJECT_ALARM, INJECT_EXCEPTIONS = 0x7000, 0x7001
FAULT, ENABLED, RUNNING, DONE, HOMED = 0x01, 0x02, 0x04, 0x10, 0x20
TICK_S = 0.002


def i32(high, low):
    value = (high << 16) | low
    return value - (1 << 32) if value & 0x80000000 else value


class Drive:
    def __init__(self, ppr, start_delay_s):
        self.ppr = ppr
        self.start_delay_s = start_delay_s
        self.position = 0.0  # pulses
        self.velocity = 0.0  # pulses/s, signed
        self.target = 0.0
        self.moving = False
        self.start_at = None
        self.homing = False
        self.fault = False
        self.homed = True
        self.alarm = 0
        self.refuse = 0


class DriveBlock(ModbusSequentialDataBlock):
    def __init__(self, drive):
        super().__init__(0, [0] * 0x7010)
        self.drive = drive
        super().setValues(PPR, [drive.ppr >> 16, drive.ppr & 0xFFFF])
        super().setValues(VELOCITY, [60])
        super().setValues(ACCEL, [100])
        super().setValues(DECEL, [100])
        self.refresh()

    def validate(self, address, count=1):
        if self.drive.refuse > 0:
            self.drive.refuse -= 1
            return False
        return super().validate(address, count)

    def refresh(self):
        d = self.drive
        pulses = int(round(d.position)) & 0xFFFFFFFF
        super().setValues(FEEDBACK, [pulses >> 16, pulses & 0xFFFF])
        bits = ENABLED
        if d.fault:
            bits |= FAULT
        if d.moving and d.start_at is None:
            bits |= RUNNING
        if not d.moving:
            bits |= DONE
        if d.homed:
            bits |= HOMED
        super().setValues(STATUS, [bits])
        super().setValues(ALARM, [d.alarm])

    def setValues(self, address, values):
        super().setValues(address, values)
        d = self.drive
        for offset, value in enumerate(values):
            register = address + offset
            if register == COMMAND:
                self.command(value)
            elif register == CONTROL and value == 0x1111 and d.fault:
                d.fault, d.alarm, d.homed = False, 0, False
            elif register == INJECT_ALARM and value:
                d.fault, d.alarm, d.moving, d.velocity = True, value, False, 0.0
            elif register == INJECT_EXCEPTIONS:
                d.refuse = value
        self.refresh()

    def command(self, value):
        d = self.drive
        if value == 0x40:
            d.moving, d.velocity, d.homing, d.start_at = False, 0.0, False, None
            return
        if d.fault:
            return
        if value == 0x10 and self.getValues(MODE, 1)[0] == 0x01:
            high, low = self.getValues(TARGET, 2)
            d.target = float(i32(high, low))
            d.moving, d.homing = True, False
            d.start_at = time.monotonic() + d.start_delay_s
        elif value == 0x20:
            d.target, d.moving, d.homing = 0.0, True, True
            d.start_at = time.monotonic() + d.start_delay_s
        elif value == 0x21:
            d.position, d.target = 0.0, 0.0

    def tick(self):
        d = self.drive
        if d.moving and d.start_at is not None and time.monotonic() >= d.start_at:
            d.start_at = None
        if d.moving and d.start_at is None:
            rpm = 120 if d.homing else max(1, self.getValues(VELOCITY, 1)[0])
            accel_ms = max(1, self.getValues(ACCEL, 1)[0])
            v_max = rpm * d.ppr / 60.0
            accel = (1000.0 * d.ppr / 60.0) / (accel_ms / 1000.0)  # pulses/s^2
            remaining = d.target - d.position
            direction = 1.0 if remaining > 0 else -1.0
            stopping = d.velocity * d.velocity / (2.0 * accel)
            speed = abs(d.velocity)
            if abs(remaining) <= stopping + 1e-9 or speed > v_max:
                speed = max(speed - accel * TICK_S, 0.0)
            else:
                speed = min(speed + accel * TICK_S, v_max)
            step = max(speed, accel * TICK_S) * TICK_S
            if abs(remaining) <= step:
                d.position, d.velocity, d.moving = d.target, 0.0, False
                if d.homing:
                    d.homing, d.homed = False, True
            else:
                d.position += direction * step
                d.velocity = direction * speed
        self.refresh()


async def run(args):
    drive = Drive(args.ppr, args.start_delay_ms / 1000.0)
    block = DriveBlock(drive)
    context = ModbusServerContext(slaves={1: ModbusSlaveContext(hr=block, zero_mode=True)}, single=False)
    if args.rtu:
        server = ModbusSerialServer(context, ModbusRtuFramer, port=args.rtu, baudrate=115200, timeout=0.005)
        await server.start()
    else:
        server = ModbusTcpServer(context, ModbusSocketFramer, address=("127.0.0.1", args.tcp_port), allow_reuse_address=True)
        asyncio.ensure_future(server.serve_forever())
        await server.serving
        port = server.server.sockets[0].getsockname()[1]
        with open(args.tcp_port_file + ".tmp", "w") as f:
            f.write(f"{port}\n")
        os.rename(args.tcp_port_file + ".tmp", args.tcp_port_file)
    while True:
        block.tick()
        await asyncio.sleep(TICK_S)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--tcp-port-file")
    parser.add_argument("--tcp-port", type=int, default=0, help="0: a free port, written to --tcp-port-file")
    parser.add_argument("--rtu")
    parser.add_argument("--ppr", type=int, default=10000)
    parser.add_argument("--start-delay-ms", type=float, default=20.0)
    args = parser.parse_args()
    if not args.tcp_port_file and not args.rtu:
        parser.error("need --tcp-port-file or --rtu")
    logging.basicConfig(level=logging.CRITICAL)
    asyncio.run(run(args))


if __name__ == "__main__":
    main()
