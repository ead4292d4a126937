// Regression test of deploy/fastdds/patches/0026-proxy-pool-never-waits.patch:
// the discovery code's pool of temporary proxies hands out a proxy beyond its
// size instead of waiting for one.
//
// Fast DDS 2.9.1 keeps 4 temporary WriterProxyData and 4 ReaderProxyData per
// participant (ProxyPool, a member of PDP); ProxyPool::get() waited until one
// was given back. The discovery code takes one while it holds a builtin
// reader's mutex (the EDP listeners, called with it held) and holds one while
// it waits for such a mutex (EDPSimple::assignRemoteEndpoints, called for every
// new participant). With 0024 a TCP port's connections are received
// concurrently: in the load benchmark's open mode (50 homes starting at once
// through the Discovery Server) the server wedged in 2 of 11 start-ups, 0 of 50
// homes discovered in 180 s; gdb of the server: 23 receive threads waiting in
// ProxyPool::get (PDPServer::assignRemoteEndpoints), 4 in
// EDPSimple::assignRemoteEndpoints -> StatefulReader::matched_writer_add
// waiting for the publications reader's mutex, each holding a proxy, and that
// mutex's holder (EDPServerPUBListener -> add_writer_from_change) waiting in
// ProxyPool::get. The pool is the header's template, instantiated inside the
// library from the same header; this test holds all of a pool's proxies and
// asks for one more, and destroys a pool with an extra proxy still out.
#include <gtest/gtest.h>

#include <fastrtps/utils/ProxyPool.hpp>

#include <atomic>
#include <chrono>
#include <future>
#include <thread>
#include <vector>

using namespace std::chrono_literals;

namespace {

struct Proxy {
  int value = 0;
};

TEST(ProxyPool, AProxyBeyondThePoolIsMadeInsteadOfWaitedFor) {
  eprosima::ProxyPool<Proxy, 4> pool(Proxy{7});
  std::vector<decltype(pool.get())> held;
  for (int i = 0; i < 4; ++i) held.push_back(pool.get());
  ASSERT_EQ(pool.available(), 0u);

  // In a thread: with 2.9.1's pool this waits until one is given back.
  std::promise<int> got;
  auto value = got.get_future();
  std::promise<void> release;
  std::thread taker([&] {
    auto p = pool.get();
    got.set_value(p->value);
    release.get_future().wait();  // hold it while the pool is checked
  });
  const bool answered = value.wait_for(2s) == std::future_status::ready;
  if (!answered) held.clear();  // let the waiting thread go, then fail
  const int v = value.get();
  EXPECT_TRUE(answered) << "ProxyPool::get() waited with all 4 proxies in use";
  EXPECT_EQ(v, 7) << "the extra proxy is not a copy of the prototype";
  if (answered) {
    EXPECT_EQ(pool.available(), 0u) << "the extra proxy was taken from the pool";
  }
  release.set_value();
  taker.join();

  // The extra one is not the pool's: giving it back leaves the 4 in use;
  // giving those back returns all 4, and each can be had again.
  EXPECT_EQ(pool.available(), answered ? 0u : 4u);
  held.clear();
  EXPECT_EQ(pool.available(), 4u);
  for (int i = 0; i < 4; ++i) held.push_back(pool.get());
  EXPECT_EQ(pool.available(), 0u);
  held.clear();
}

// The pool's destructor waited for its own proxies to come back (their
// deleter is the pool's); it must wait for an extra one too, else giving that
// back touches a destroyed pool.
TEST(ProxyPool, ItsDestructionWaitsForAnExtraProxyToComeBack) {
  auto* pool = new eprosima::ProxyPool<Proxy, 4>(Proxy{7});
  std::vector<decltype(pool->get())> held;
  for (int i = 0; i < 4; ++i) held.push_back(pool->get());
  std::promise<void> taken;
  std::atomic<bool> given_back{false};
  std::thread taker([&] {
    auto p = pool->get();
    taken.set_value();
    std::this_thread::sleep_for(300ms);
    given_back.store(true);
  });  // p is given back here, after the flag
  if (taken.get_future().wait_for(2s) != std::future_status::ready) {
    held.clear();
    taker.join();
    delete pool;
    FAIL() << "ProxyPool::get() waited with all 4 proxies in use";
  }
  held.clear();
  delete pool;  // must not return before the extra proxy is back
  EXPECT_TRUE(given_back.load()) << "the pool was destroyed with a proxy of it still out";
  taker.join();
}

}  // namespace
