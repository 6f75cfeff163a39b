#pragma once
// A test CA and the certificates it signs, made at run time with openssl (nothing committed):
// for goniod's TLS listener (tls_test.cpp, the dashboard's browser test).

#include <cstdlib>
#include <fstream>
#include <string>

#include "api_harness.h"

namespace gonio::api::test {

// Runs `command` in a shell; whether it exited 0.
inline bool shell(const std::string& command) {
  return std::system((command + " >/dev/null 2>&1").c_str()) == 0;
}

// A test CA, and certificates it signs, in a folder of their own.
struct Pki {
  TempDir dir;
  fs::path ca, ca_key, other_ca, cert, key, wrong_name_cert, wrong_name_key, stray_key;
  bool made = false;

  Pki() {
    const std::string o = GONIO_OPENSSL;
    const fs::path d = dir.path;
    auto ec_key = [&](const fs::path& p) {
      return shell(o + " genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out " + p.string());
    };
    auto self_signed = [&](const fs::path& key, const fs::path& out, const std::string& cn) {
      return shell(o + " req -x509 -new -key " + key.string() + " -out " + out.string() + " -days 2 -subj /CN=" + cn +
                   " -addext basicConstraints=critical,CA:TRUE -addext keyUsage=critical,keyCertSign,cRLSign");
    };
    // A server certificate for `san`, signed by the CA.
    auto server = [&](const fs::path& key, const fs::path& out, const std::string& san) {
      const fs::path csr = d / (out.stem().string() + ".csr"), ext = d / (out.stem().string() + ".ext");
      std::ofstream(ext) << "subjectAltName=" << san
                         << "\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth\n";
      return ec_key(key) &&
             shell(o + " req -new -key " + key.string() + " -out " + csr.string() + " -subj /CN=goniod") &&
             shell(o + " x509 -req -in " + csr.string() + " -CA " + ca.string() + " -CAkey " + ca_key.string() +
                   " -CAcreateserial -out " + out.string() + " -days 2 -extfile " + ext.string());
    };
    ca = d / "ca.pem";
    ca_key = d / "ca.key";
    other_ca = d / "other-ca.pem";
    cert = d / "server.pem";
    key = d / "server.key";
    wrong_name_cert = d / "elsewhere.pem";
    wrong_name_key = d / "elsewhere.key";
    stray_key = d / "stray.key";
    made = ec_key(ca_key) && self_signed(ca_key, ca, "gonio-test-CA") && ec_key(d / "other-ca.key") &&
           self_signed(d / "other-ca.key", other_ca, "another-CA") && server(key, cert, "IP:127.0.0.1") &&
           server(wrong_name_key, wrong_name_cert, "DNS:gantry.invalid") && ec_key(stray_key);
    for (const auto& k : {key, wrong_name_key, stray_key, ca_key})
      fs::permissions(k, fs::perms::owner_read | fs::perms::owner_write);
  }

  // The server certificate's public key as Chromium pins it: base64 of SHA-256 of its SPKI.
  std::string spki_hash() const {
    const std::string o = GONIO_OPENSSL;
    const fs::path out = dir.path / "spki.txt";
    shell("(" + o + " x509 -in " + cert.string() + " -pubkey -noout | " + o + " pkey -pubin -outform der | " + o +
          " dgst -sha256 -binary | " + o + " base64 -A > " + out.string() + ")");
    std::ifstream in(out);
    std::string h;
    std::getline(in, h);
    return h;
  }
};

}  // namespace gonio::api::test
