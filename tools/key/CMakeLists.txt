# fls-key: generates a vehicle's pre-shared link key and checks one (docs/security.md).
fls_executable(fls-key SOURCES app/main.cc DEPS fls_common)
