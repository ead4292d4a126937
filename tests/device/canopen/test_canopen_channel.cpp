// CAN channel layer: frames, virtual bus, SocketCAN (skipped without kernel CAN).
#include <gtest/gtest.h>

#include <linux/can.h>
#include <linux/can/error.h>

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <thread>

#include "device/canopen/can_capture.hpp"
#include "device/canopen/socketcan_channel.hpp"
#include "device/canopen/virtual_can.hpp"

using namespace rehab::can;
using namespace std::chrono_literals;

TEST(CanFrame, MakeAndValidity) {
  auto f = CanFrame::make(0x181, {1, 2, 3});
  EXPECT_EQ(f.id, 0x181u);
  EXPECT_EQ(f.dlc, 3);
  EXPECT_EQ(f.payload().size(), 3u);
  EXPECT_TRUE(f.valid());
  f.id = 0x800;
  EXPECT_FALSE(f.valid());
  f.extended = true;
  EXPECT_TRUE(f.valid());
  f.dlc = 9;
  EXPECT_FALSE(f.valid());
  CanFrame r;
  r.rtr = true;
  r.dlc = 8;
  EXPECT_TRUE(r.payload().empty());
  const std::uint8_t many[10] = {};
  EXPECT_EQ(CanFrame::make(1, std::span<const std::uint8_t>(many, 10)).dlc, 8);
}

TEST(VirtualCan, DeliversToOthersNotSender) {
  VirtualCanBus bus;
  auto a = bus.open("a"), b = bus.open("b"), c = bus.open("c");
  ASSERT_FALSE(a->send(CanFrame::make(0x123, {0xAA})));
  CanFrame f;
  EXPECT_FALSE(b->receive(f, 0ns));
  EXPECT_EQ(f.id, 0x123u);
  EXPECT_GT(f.timestamp_ns, 0);
  EXPECT_FALSE(c->receive(f, 0ns));
  EXPECT_EQ(a->receive(f, 0ns), CanError::timeout);
  EXPECT_EQ(a->counters().tx_frames, 1u);
  EXPECT_EQ(b->counters().rx_frames, 1u);
}

TEST(VirtualCan, ReceiveTimeoutWaitsAndWakes) {
  VirtualCanBus bus;
  auto a = bus.open(), b = bus.open();
  CanFrame f;
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(b->receive(f, 5ms), CanError::timeout);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 4ms);
  std::thread t([&] {
    std::this_thread::sleep_for(2ms);
    (void)a->send(CanFrame::make(0x10, {}));
  });
  EXPECT_FALSE(b->receive(f, 1s));
  t.join();
}

TEST(VirtualCan, Filters) {
  VirtualCanBus bus;
  auto a = bus.open(), b = bus.open();
  const CanFilter only_tpdo1[] = {{0x180, 0x780, false}};
  ASSERT_FALSE(b->set_filters(only_tpdo1));
  (void)a->send(CanFrame::make(0x181, {1}));
  (void)a->send(CanFrame::make(0x701, {5}));
  CanFrame ext = CanFrame::make(0x181, {1});
  ext.extended = true;
  (void)a->send(ext);
  CanFrame f;
  ASSERT_FALSE(b->receive(f, 0ns));
  EXPECT_EQ(f.id, 0x181u);
  EXPECT_FALSE(f.extended);
  EXPECT_EQ(b->receive(f, 0ns), CanError::timeout);
  ASSERT_FALSE(b->set_filters({}));
  (void)a->send(CanFrame::make(0x701, {5}));
  EXPECT_FALSE(b->receive(f, 0ns));
}

TEST(VirtualCan, InvalidFrameRefused) {
  VirtualCanBus bus;
  auto a = bus.open();
  CanFrame f;
  f.dlc = 9;
  EXPECT_EQ(a->send(f), CanError::invalid_frame);
  EXPECT_EQ(a->counters().tx_errors, 1u);
}

TEST(VirtualCan, BusOffStopsTrafficAndRestartIsCounted) {
  VirtualCanBus bus;
  auto a = bus.open(), b = bus.open();
  a->set_local_state(BusState::bus_off);
  EXPECT_EQ(a->bus_state(), BusState::bus_off);
  EXPECT_EQ(a->send(CanFrame::make(1, {})), CanError::bus_off);
  (void)b->send(CanFrame::make(2, {}));
  CanFrame f;
  EXPECT_EQ(a->receive(f, 0ns), CanError::timeout) << "a bus-off controller hears nothing";
  EXPECT_EQ(a->counters().bus_off_events, 1u);
  a->set_local_state(BusState::error_active);
  EXPECT_EQ(a->counters().restarts, 1u);
  EXPECT_FALSE(a->send(CanFrame::make(1, {})));

  bus.set_bus_state(BusState::error_passive);
  EXPECT_EQ(b->bus_state(), BusState::error_passive);
  bus.set_bus_state(BusState::bus_off);
  EXPECT_EQ(b->send(CanFrame::make(3, {})), CanError::bus_off);
  bus.set_bus_state(BusState::error_active);
  EXPECT_EQ(b->counters().restarts, 1u);
  EXPECT_EQ(b->bus_state(), BusState::error_active);
}

TEST(VirtualCan, DropAndInject) {
  VirtualCanBus bus;
  auto a = bus.open(), b = bus.open();
  bus.drop_next(2);
  for (std::uint8_t i = 0; i < 3; ++i) (void)a->send(CanFrame::make(0x100 + i, {}));
  CanFrame f;
  ASSERT_FALSE(b->receive(f, 0ns));
  EXPECT_EQ(f.id, 0x102u);
  EXPECT_EQ(bus.frames_dropped(), 2u);
  bus.set_drop_filter(0x700, 0x780);
  (void)a->send(CanFrame::make(0x705, {5}));
  EXPECT_EQ(b->receive(f, 0ns), CanError::timeout);
  bus.clear_drop_filter();
  bus.inject(CanFrame::make(0x7FF, {1, 2}));
  EXPECT_FALSE(a->receive(f, 0ns));
  EXPECT_FALSE(b->receive(f, 0ns));
  EXPECT_EQ(f.id, 0x7FFu);
}

TEST(VirtualCan, OverrunCounted) {
  VirtualCanBus bus(4);
  auto a = bus.open(), b = bus.open();
  for (int i = 0; i < 6; ++i) (void)a->send(CanFrame::make(1, {}));
  EXPECT_EQ(b->counters().rx_overruns, 2u);
}

TEST(VirtualCan, ChannelOutlivesBus) {
  std::unique_ptr<VirtualCanChannel> a;
  {
    VirtualCanBus bus;
    a = bus.open();
  }
  EXPECT_EQ(a->send(CanFrame::make(1, {})), CanError::closed);
}

TEST(VirtualCan, ConcurrentSendersLoseNothing) {
  VirtualCanBus bus(100000);
  auto rx = bus.open();
  std::vector<std::unique_ptr<VirtualCanChannel>> tx;
  for (int i = 0; i < 4; ++i) tx.push_back(bus.open());
  std::vector<std::thread> ts;
  for (int i = 0; i < 4; ++i) {
    ts.emplace_back([&, i] {
      for (int k = 0; k < 2000; ++k) (void)tx[static_cast<std::size_t>(i)]->send(CanFrame::make(static_cast<std::uint32_t>(i), {}));
    });
  }
  std::size_t got = 0;
  CanFrame f;
  while (got < 8000 && !rx->receive(f, 1s)) ++got;
  for (auto& t : ts) t.join();
  EXPECT_EQ(got, 8000u);
}

TEST(CanError, CategoryMessages) {
  std::error_code ec = CanError::bus_off;
  EXPECT_EQ(std::string(ec.category().name()), "can");
  EXPECT_NE(ec.message().find("bus-off"), std::string::npos);
  EXPECT_EQ(to_string(BusState::error_passive), "error-passive");
}

// --- SocketCAN ---------------------------------------------------------------

TEST(SocketCan, OpenVcan0OrSkip) {
  auto ch = SocketCanChannel::open("vcan0");
  if (!ch) {
    if (ch.error().message.find("SocketCAN not available on this kernel") != std::string::npos) {
      GTEST_SKIP() << ch.error().message;
    }
    GTEST_SKIP() << "no vcan0 interface: " << ch.error().message;
  }
  // With a vcan0: a second socket sees what the first sends.
  auto other = SocketCanChannel::open("vcan0");
  ASSERT_TRUE(other) << other.error().message;
  const CanFilter f[] = {{0x123, 0x7FF, false}};
  ASSERT_FALSE((*other)->set_filters(f));
  ASSERT_FALSE((*ch)->send(CanFrame::make(0x123, {1, 2, 3})));
  CanFrame r;
  ASSERT_FALSE((*other)->receive(r, 100ms));
  EXPECT_EQ(r.id, 0x123u);
  EXPECT_EQ(r.dlc, 3);
  EXPECT_GT(r.timestamp_ns, 0);
}

TEST(SocketCan, MissingInterfaceIsAClearError) {
  auto ch = SocketCanChannel::open("nocan7");
  ASSERT_FALSE(ch);
  const auto& m = ch.error().message;
  EXPECT_TRUE(m.find("SocketCAN not available on this kernel") != std::string::npos ||
              m.find("no CAN interface 'nocan7'") != std::string::npos)
      << m;
  EXPECT_FALSE(SocketCanChannel::open(""));
}

TEST(SocketCan, ErrorFrameInterpretation) {
  std::uint8_t d[8] = {};
  auto fx = interpret_error_frame(BusState::error_active, CAN_ERR_FLAG | CAN_ERR_BUSOFF, d);
  EXPECT_EQ(fx.state, BusState::bus_off);
  EXPECT_TRUE(fx.bus_off);
  fx = interpret_error_frame(BusState::bus_off, CAN_ERR_FLAG | CAN_ERR_RESTARTED, d);
  EXPECT_EQ(fx.state, BusState::error_active);
  EXPECT_TRUE(fx.restarted);
  d[1] = CAN_ERR_CRTL_TX_PASSIVE;
  fx = interpret_error_frame(BusState::error_active, CAN_ERR_FLAG | CAN_ERR_CRTL, d);
  EXPECT_EQ(fx.state, BusState::error_passive);
  d[1] = CAN_ERR_CRTL_RX_WARNING;
  fx = interpret_error_frame(BusState::error_active, CAN_ERR_FLAG | CAN_ERR_CRTL, d);
  EXPECT_EQ(fx.state, BusState::error_warning);
  d[1] = CAN_ERR_CRTL_ACTIVE;
  fx = interpret_error_frame(BusState::error_passive, CAN_ERR_FLAG | CAN_ERR_CRTL, d);
  EXPECT_EQ(fx.state, BusState::error_active);
  d[1] = 0;
  fx = interpret_error_frame(BusState::error_passive, CAN_ERR_FLAG | CAN_ERR_ACK, d);
  EXPECT_EQ(fx.state, BusState::error_passive) << "a missing ACK alone does not change the state";
}

// ---------------------------------------------------------------- bus capture (can_capture.hpp)

TEST(CanCapture, PcapHeaderAndRecordLayout) {
  const auto h = pcap_file_header();
  EXPECT_EQ(h[0], 0x4D);  // a1b23c4d little-endian: nanosecond time stamps
  EXPECT_EQ(h[3], 0xA1);
  EXPECT_EQ(h[4], 2);
  EXPECT_EQ(h[6], 4);
  EXPECT_EQ(h[16], 16);   // snaplen
  EXPECT_EQ(h[20], 227);  // LINKTYPE_CAN_SOCKETCAN
  auto f = CanFrame::make(0x181, {0x37, 0x12, 0xAA});
  const auto r = pcap_record(f, 1'700'000'000'123'456'789);
  EXPECT_EQ(r[0] | r[1] << 8 | r[2] << 16 | r[3] << 24, 1'700'000'000);
  EXPECT_EQ(r[4] | r[5] << 8 | r[6] << 16 | r[7] << 24, 123'456'789);
  EXPECT_EQ(r[8], 16);
  EXPECT_EQ(r[12], 16);
  // can_id in network byte order
  EXPECT_EQ(r[16], 0x00);
  EXPECT_EQ(r[17], 0x00);
  EXPECT_EQ(r[18], 0x01);
  EXPECT_EQ(r[19], 0x81);
  EXPECT_EQ(r[20], 3);  // length
  EXPECT_EQ(r[24], 0x37);
  EXPECT_EQ(r[26], 0xAA);
  EXPECT_EQ(r[27], 0x00);
  CanFrame e;
  e.id = 0x1ABCDEF0;
  e.extended = true;
  e.rtr = true;
  e.dlc = 2;
  const auto x = pcap_record(e, 0);
  EXPECT_EQ(x[16], 0x80 | 0x40 | 0x1A);  // EFF and RTR flags
  EXPECT_EQ(x[19], 0xF0);
  EXPECT_EQ(x[24], 0x00);  // an RTR frame carries no data
}

TEST(CanCapture, CandumpLines) {
  std::array<char, kCandumpLineMax> b;
  auto line = [&](const CanFrame& f, std::int64_t t, const std::string& ifn) {
    return std::string(b.data(), candump_line(f, t, ifn, b));
  };
  EXPECT_EQ(line(CanFrame::make(0x181, {0x37, 0x12, 0x00, 0x0A}), 1'700'000'000'000'123'999, "can0"),
            "(1700000000.000123) can0 181#3712000A\n");
  EXPECT_EQ(line(CanFrame::make(0x080, {}), 5'000'000'000, "virtual"), "(5.000000) virtual 080#\n");
  CanFrame r;
  r.id = 0x1234567;
  r.extended = true;
  r.rtr = true;
  EXPECT_EQ(line(r, 0, "a-very-long-interface-name"), "(0.000000) a-very-long-int 01234567#R\n");
}

TEST(CanCapture, RecordsBothDirectionsInTimeOrderAndCountsDrops) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("rehab-capture-" + std::to_string(::getpid()) + ".log")).string();
  VirtualCanBus bus;
  auto cap = CanCapture::open(path, CaptureFormat::candump, "vcan0", 4);
  ASSERT_TRUE(cap) << cap.error().message;
  CapturingChannel master(bus.open("master"), **cap);
  auto node = bus.open("node");
  auto from_node = CanFrame::make(0x701, {0x05});
  ASSERT_FALSE(node->send(from_node));  // on the wire first ...
  ASSERT_FALSE(master.send(CanFrame::make(0x000, {0x01, 0x00})));
  CanFrame got;
  ASSERT_FALSE(master.receive(got, std::chrono::milliseconds(10)));  // ... read by the master later
  EXPECT_EQ((*cap)->recorded(), 2u);
  for (int i = 0; i < 10; ++i) (void)master.send(CanFrame::make(0x080, {}));  // queue of 4: some are dropped
  EXPECT_GT((*cap)->dropped(), 0u);
  ASSERT_TRUE((*cap)->close());
  EXPECT_EQ((*cap)->written(), (*cap)->recorded());
  std::ifstream in(path);
  std::string first, second;
  std::getline(in, first);
  std::getline(in, second);
  EXPECT_NE(first.find(" vcan0 701#05"), std::string::npos) << first;  // time order, not reading order
  EXPECT_NE(second.find(" vcan0 000#0100"), std::string::npos) << second;
  std::filesystem::remove(path);
}

TEST(CanCapture, UnwritableFileIsRefusedAtOpen) {
  auto cap = CanCapture::open("/nonexistent-dir/bus.pcap", CaptureFormat::pcap, "can0");
  ASSERT_FALSE(cap);
  EXPECT_NE(cap.error().message.find("/nonexistent-dir/bus.pcap"), std::string::npos) << cap.error().message;
}
