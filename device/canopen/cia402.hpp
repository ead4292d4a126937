#pragma once
// CiA 402 (IEC 61800-7-201) drive profile: the power state machine decoded
// from the statusword 0x6041, the controlword 0x6040 commands that drive it,
// modes of operation 0x6060/0x6061 and the object indices used.
//
// Pure constexpr functions; real-time safe. Used by both the master-side
// Cia402Axis and the simulated drive.
#include <cstdint>
#include <optional>
#include <string_view>

namespace rehab::canopen::cia402 {

namespace obj {
inline constexpr std::uint16_t error_code = 0x603F;
inline constexpr std::uint16_t controlword = 0x6040;
inline constexpr std::uint16_t statusword = 0x6041;
inline constexpr std::uint16_t quick_stop_option = 0x605A;
inline constexpr std::uint16_t modes_of_operation = 0x6060;
inline constexpr std::uint16_t modes_display = 0x6061;
inline constexpr std::uint16_t position_actual = 0x6064;
inline constexpr std::uint16_t following_error_window = 0x6065;
inline constexpr std::uint16_t following_error_timeout = 0x6066;
inline constexpr std::uint16_t position_window = 0x6067;
inline constexpr std::uint16_t velocity_actual = 0x606C;
inline constexpr std::uint16_t target_torque = 0x6071;
inline constexpr std::uint16_t max_torque = 0x6072;
inline constexpr std::uint16_t rated_torque = 0x6076;
inline constexpr std::uint16_t torque_actual = 0x6077;
inline constexpr std::uint16_t target_position = 0x607A;
inline constexpr std::uint16_t profile_velocity = 0x6081;
inline constexpr std::uint16_t profile_acceleration = 0x6083;
inline constexpr std::uint16_t velocity_offset = 0x60B1;   // CSP: velocity feed-forward, velocity units (counts/s)
inline constexpr std::uint16_t ip_data_record = 0x60C1;    // :01 next position set-point
inline constexpr std::uint16_t ip_time_period = 0x60C2;    // :01 value, :02 index (10^index s)
inline constexpr std::uint16_t supported_modes = 0x6502;
}  // namespace obj

inline constexpr std::uint32_t kDeviceTypeServo = 0x0002'0192;  // 0x1000: CiA 402 servo drive

enum class State : std::uint8_t {
  not_ready_to_switch_on,
  switch_on_disabled,
  ready_to_switch_on,
  switched_on,
  operation_enabled,
  quick_stop_active,
  fault_reaction_active,
  fault,
};
[[nodiscard]] std::string_view to_string(State s) noexcept;

// Statusword bits.
namespace sw {
inline constexpr std::uint16_t ready_to_switch_on = 1u << 0;
inline constexpr std::uint16_t switched_on = 1u << 1;
inline constexpr std::uint16_t operation_enabled = 1u << 2;
inline constexpr std::uint16_t fault = 1u << 3;
inline constexpr std::uint16_t voltage_enabled = 1u << 4;
inline constexpr std::uint16_t quick_stop = 1u << 5;  // 0 = quick stop active
inline constexpr std::uint16_t switch_on_disabled = 1u << 6;
inline constexpr std::uint16_t warning = 1u << 7;
inline constexpr std::uint16_t remote = 1u << 9;
inline constexpr std::uint16_t target_reached = 1u << 10;
inline constexpr std::uint16_t internal_limit = 1u << 11;
inline constexpr std::uint16_t op_specific_12 = 1u << 12;  // IP: ip mode active; PP: set-point acknowledge
inline constexpr std::uint16_t op_specific_13 = 1u << 13;  // PP/CSP: following error
}  // namespace sw

// Decodes the power state from a statusword (the CiA 402 bit patterns).
[[nodiscard]] constexpr State decode_statusword(std::uint16_t s) noexcept {
  if ((s & 0x4F) == 0x00) return State::not_ready_to_switch_on;
  if ((s & 0x4F) == 0x40) return State::switch_on_disabled;
  if ((s & 0x6F) == 0x21) return State::ready_to_switch_on;
  if ((s & 0x6F) == 0x23) return State::switched_on;
  if ((s & 0x6F) == 0x27) return State::operation_enabled;
  if ((s & 0x6F) == 0x07) return State::quick_stop_active;
  if ((s & 0x4F) == 0x0F) return State::fault_reaction_active;
  if ((s & 0x4F) == 0x08) return State::fault;
  // Unlisted patterns: treat as fault-like when the fault bit is set, else not ready.
  return (s & sw::fault) ? State::fault : State::not_ready_to_switch_on;
}

// The statusword bits (0-6) a drive reports in each state.
[[nodiscard]] constexpr std::uint16_t statusword_bits(State s) noexcept {
  switch (s) {
    case State::not_ready_to_switch_on: return 0x0000;
    case State::switch_on_disabled: return 0x0040;
    case State::ready_to_switch_on: return 0x0021 | sw::voltage_enabled;
    case State::switched_on: return 0x0023 | sw::voltage_enabled;
    case State::operation_enabled: return 0x0027 | sw::voltage_enabled;
    case State::quick_stop_active: return 0x0007 | sw::voltage_enabled;
    case State::fault_reaction_active: return 0x000F | sw::voltage_enabled;
    case State::fault: return 0x0008;
  }
  return 0;
}

// Device control commands (CiA 402 table "device control commands").
enum class Command : std::uint8_t {
  none,               // hold the present state (no transition requested)
  shutdown,           // 0b0xxx x110: -> ready to switch on (transitions 2, 6, 8)
  switch_on,          // 0b0xxx 0111: -> switched on (3)
  switch_on_enable,   // 0b0xxx 1111 from ready to switch on: 3 then 4
  enable_operation,   // 0b0xxx 1111: -> operation enabled (4, 16)
  disable_voltage,    // 0b0xxx xx0x: -> switch on disabled (7, 9, 10, 12)
  quick_stop,         // 0b0xxx x01x: -> quick stop active (11) or switch on disabled (7, 10)
  disable_operation,  // 0b0xxx 0111: -> switched on (5)
  fault_reset,        // 0bxxxx xxxx rising edge of bit 7: fault -> switch on disabled (15)
};
[[nodiscard]] std::string_view to_string(Command c) noexcept;

namespace cw {
inline constexpr std::uint16_t switch_on = 1u << 0;
inline constexpr std::uint16_t enable_voltage = 1u << 1;
inline constexpr std::uint16_t quick_stop = 1u << 2;  // 0 = quick stop
inline constexpr std::uint16_t enable_operation = 1u << 3;
inline constexpr std::uint16_t op_specific_4 = 1u << 4;  // IP: enable ip mode; PP: new set-point
inline constexpr std::uint16_t op_specific_5 = 1u << 5;  // PP: change set immediately
inline constexpr std::uint16_t op_specific_6 = 1u << 6;  // PP: relative
inline constexpr std::uint16_t fault_reset = 1u << 7;
inline constexpr std::uint16_t halt = 1u << 8;
inline constexpr std::uint16_t command_mask = 0x008F;
}  // namespace cw

// Controlword bits 0-3 and 7 for a command (mode-specific bits left 0).
[[nodiscard]] constexpr std::uint16_t controlword_for(Command c) noexcept {
  switch (c) {
    case Command::none: return 0x0000;
    case Command::shutdown: return 0x0006;
    case Command::switch_on: return 0x0007;
    case Command::switch_on_enable: return 0x000F;
    case Command::enable_operation: return 0x000F;
    case Command::disable_voltage: return 0x0000;
    case Command::quick_stop: return 0x0002;
    case Command::disable_operation: return 0x0007;
    case Command::fault_reset: return 0x0080;
  }
  return 0;
}

// The command a drive reads from a controlword (bit 7 edge handled by the caller).
[[nodiscard]] constexpr Command decode_controlword(std::uint16_t c) noexcept {
  if ((c & 0x02) == 0) return Command::disable_voltage;       // xxxx xx0x
  if ((c & 0x06) == 0x02) return Command::quick_stop;         // xxxx x01x
  if ((c & 0x07) == 0x06) return Command::shutdown;           // xxxx x110
  if ((c & 0x0F) == 0x07) return Command::switch_on;          // xxxx 0111 (= disable operation)
  return Command::enable_operation;                           // xxxx 1111
}

// What the slave state machine does with `cmd` in state `s` (transitions
// 2-12, 15, 16). `quick_stop_option` is 0x605A: 5..8 keep the drive in
// quick stop active (so enable operation returns to operation enabled),
// 0..4 end the quick stop in switch on disabled (the caller completes that
// after the stop ramp). Returns the next state (same state: no transition).
[[nodiscard]] constexpr State slave_transition(State s, Command cmd, bool fault_reset_edge,
                                               std::int16_t quick_stop_option) noexcept {
  switch (s) {
    case State::not_ready_to_switch_on: return State::switch_on_disabled;  // 1 (automatic)
    case State::switch_on_disabled:
      return cmd == Command::shutdown ? State::ready_to_switch_on : s;  // 2
    case State::ready_to_switch_on:
      if (cmd == Command::switch_on) return State::switched_on;  // 3
      if (cmd == Command::enable_operation) return State::switched_on;  // 3 (4 follows on the next evaluation)
      if (cmd == Command::disable_voltage || cmd == Command::quick_stop) return State::switch_on_disabled;  // 7
      return s;
    case State::switched_on:
      if (cmd == Command::enable_operation) return State::operation_enabled;  // 4
      if (cmd == Command::shutdown) return State::ready_to_switch_on;         // 6
      if (cmd == Command::disable_voltage || cmd == Command::quick_stop) return State::switch_on_disabled;  // 10
      return s;
    case State::operation_enabled:
      if (cmd == Command::switch_on) return State::switched_on;           // 5 (disable operation)
      if (cmd == Command::shutdown) return State::ready_to_switch_on;     // 8
      if (cmd == Command::disable_voltage) return State::switch_on_disabled;  // 9
      if (cmd == Command::quick_stop) return State::quick_stop_active;    // 11
      return s;
    case State::quick_stop_active:
      if (cmd == Command::disable_voltage) return State::switch_on_disabled;  // 12
      if (cmd == Command::enable_operation && quick_stop_option >= 5 && quick_stop_option <= 8) {
        return State::operation_enabled;  // 16
      }
      return s;
    case State::fault_reaction_active: return s;  // 14 is automatic, when the reaction completes
    case State::fault:
      return fault_reset_edge ? State::switch_on_disabled : s;  // 15
  }
  return s;
}

// Master side: the next command on the way from `s` towards operation
// enabled (`enable` true) or towards switch on disabled (`enable` false).
// Fault and fault reaction states return none: faults are reset explicitly.
[[nodiscard]] constexpr Command next_command(State s, bool enable) noexcept {
  if (!enable) {
    switch (s) {
      case State::switch_on_disabled:
      case State::not_ready_to_switch_on:
      case State::fault:
      case State::fault_reaction_active: return Command::none;
      default: return Command::disable_voltage;
    }
  }
  switch (s) {
    case State::switch_on_disabled: return Command::shutdown;
    case State::ready_to_switch_on: return Command::switch_on;
    case State::switched_on: return Command::enable_operation;
    case State::operation_enabled: return Command::enable_operation;  // hold
    case State::quick_stop_active: return Command::enable_operation;  // 16 when the drive allows it
    default: return Command::none;
  }
}

enum class Mode : std::int8_t {
  none = 0,
  profile_position = 1,
  interpolated_position = 7,
  cyclic_sync_position = 8,
  cyclic_sync_torque = 10,
};
[[nodiscard]] std::string_view to_string(Mode m) noexcept;
[[nodiscard]] std::optional<Mode> mode_from_string(std::string_view s) noexcept;
[[nodiscard]] constexpr bool is_supported(std::int8_t m) noexcept { return m == 1 || m == 7 || m == 8 || m == 10; }

}  // namespace rehab::canopen::cia402
