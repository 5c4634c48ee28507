#pragma once
// Malformed Modbus TCP replies, as a drive or a serial gateway produces them, for the simulated drives'
// "corrupt_replies" fault (the TCP server writes these bytes itself; the in-memory register bus returns what
// libmodbus makes of them). What libmodbus 3.1.6 (Debian 12) does with each, read from its modbus.c and
// checked by tests/simulators/modbus_axis_server_test.cc:
//  - transaction_id: a complete, correct reply under another transaction id (a stale reply to an earlier
//    request) → EMBBADDATA at once (its TCP pre-check compares the id).
//  - function_code: a complete reply with the sibling function code of the same shape (03↔04, 06↔16)
//    → EMBBADDATA at once.
//  - byte_count: a self-consistent but short PDU (MBAP length agrees with the bytes sent): a read with one
//    register fewer than asked (its byte count saying so), an FC16 echo with a quantity one lower
//    → EMBBADDATA at once; an FC06 echo cut after the address (FC06 has no count to get wrong)
//    → libmodbus waits for the missing value, ETIMEDOUT after the response timeout (the byte timeout, when
//    one is set).
//  - truncated_then_close: the MBAP length announces the whole reply, half of the PDU is sent, then the
//    drive closes the connection (a gateway resetting mid-reply) → ECONNRESET at once.
//  - mbap_length: a correct PDU whose MBAP length field claims 2 bytes more than are sent. libmodbus frames
//    a reply by its function code and byte count, never by the MBAP length, so it takes the reply as good
//    (the value is right): this malformation is not detected, and does no harm to it.

#include <string>

namespace scancell::simulators {

enum class CorruptReply { transaction_id, function_code, byte_count, truncated_then_close, mbap_length };

// "transaction_id" → CorruptReply::transaction_id, …; throws std::invalid_argument listing the names.
CorruptReply corrupt_reply_from_name(const std::string& name);
const char* corrupt_reply_name(CorruptReply kind);
// "transaction_id, function_code, byte_count, truncated_then_close, mbap_length", for messages.
const char* corrupt_reply_names();
// The fault's `count` parameter as a count of replies; throws std::invalid_argument unless it is a whole
// number in 0..1000000.
int corrupt_reply_count(double count);

}  // namespace scancell::simulators
