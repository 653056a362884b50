// Live-stream (SSE) clients on raw sockets for the benchmarks: N connections to a hub's
// /api/v1/stream on one I/O thread, each handing every complete event to a callback.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>

namespace livemap::bench {

class SseClients {
 public:
  // on_event(client index, the event's text without its blank line), on the I/O thread.
  using OnEvent = std::function<void(std::size_t, std::string_view)>;
  SseClients(uint16_t port, int n, OnEvent on_event) : port_(port), on_event_(std::move(on_event)) {
    for (int i = 0; i < n; ++i) clients_.push_back(std::make_unique<Client>(ioc_, static_cast<std::size_t>(i)));
  }
  ~SseClients() { stop(); }
  SseClients(const SseClients&) = delete;
  SseClients& operator=(const SseClients&) = delete;
  void start() {
    for (auto& c : clients_) connect(*c);
    thread_ = std::thread([this] { ioc_.run(); });
  }
  void stop() {
    ioc_.stop();
    if (thread_.joinable()) thread_.join();
  }
  std::size_t size() const { return clients_.size(); }
  int connected() const { return connected_; }
  int closed() const { return closed_; }  // by the hub (or a failed read) after connecting
  uint64_t bytes() const { return bytes_; }

 private:
  struct Client {
    Client(boost::asio::io_context& ioc, std::size_t i) : socket(ioc), index(i) {}
    boost::asio::ip::tcp::socket socket;
    std::size_t index;
    std::array<char, 65536> buf{};
    std::string pending;
  };
  void connect(Client& c) {
    c.socket.async_connect({boost::asio::ip::make_address("127.0.0.1"), port_}, [this, &c](boost::system::error_code ec) {
      if (ec) return;
      auto req = std::make_shared<std::string>("GET /api/v1/stream HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n");
      boost::asio::async_write(c.socket, boost::asio::buffer(*req), [this, &c, req](boost::system::error_code e, std::size_t) {
        if (e) return;
        ++connected_;
        read(c);
      });
    });
  }
  void read(Client& c) {
    c.socket.async_read_some(boost::asio::buffer(c.buf), [this, &c](boost::system::error_code ec, std::size_t n) {
      if (ec) {
        ++closed_;
        return;
      }
      bytes_ += n;
      c.pending.append(c.buf.data(), n);
      std::size_t start = 0;
      for (std::size_t end; (end = c.pending.find("\n\n", start)) != std::string::npos; start = end + 2) {
        on_event_(c.index, std::string_view(c.pending).substr(start, end - start));
      }
      c.pending.erase(0, start);
      read(c);
    });
  }
  boost::asio::io_context ioc_;
  uint16_t port_;
  OnEvent on_event_;
  std::vector<std::unique_ptr<Client>> clients_;
  std::thread thread_;
  std::atomic<int> connected_{0}, closed_{0};
  std::atomic<uint64_t> bytes_{0};
};

// The p-th quantile by nearest rank (the smallest value with at least p of them at or below).
inline double nearest_rank(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::min<double>(static_cast<double>(v.size() - 1), std::ceil(p * static_cast<double>(v.size())) - 1));
  return v[k];
}

}  // namespace livemap::bench
