// pybind11 binding of libturb: a thin layer. Validation of Python types and
// shapes happens in the pure-Python package (python/turb); the C library
// validates values and its status codes become exceptions here. The GIL is
// released around device work.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

extern "C" {
#include "turb.h"
}

namespace py = pybind11;

namespace {

struct turb_exception {
    int status;
    std::string message;
};

void check(turb_status st)
{
    if (st != TURB_OK) throw turb_exception{(int)st, turb_last_error()};
}

using darray = py::array_t<double, py::array::c_style | py::array::forcecast>;

darray gamma_v(darray q)
{
    darray out(q.request().shape);
    const double *in = q.data();
    double *o = out.mutable_data();
    for (py::ssize_t i = 0; i < q.size(); ++i) check(turb_gamma(in[i], &o[i]));
    return out;
}

py::tuple correlation_v(darray eta, double rho)
{
    darray bp(eta.request().shape), bq(eta.request().shape);
    const double *e = eta.data();
    double *p = bp.mutable_data(), *q = bq.mutable_data();
    size_t n = (size_t)eta.size();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_correlation_n(rho, n, e, p, q);
    }
    check(st);
    return py::make_tuple(bp, bq);
}

darray spectrum_v(darray k, double rho, double f_theta_d_px)
{
    darray out(k.request().shape);
    const double *kk = k.data();
    double *o = out.mutable_data();
    turb_status st;
    {
        py::gil_scoped_release nogil;
        st = turb_spectrum(rho, f_theta_d_px, (size_t)k.size(), kk, o);
    }
    check(st);
    return out;
}

class CorrelationTable {
  public:
    CorrelationTable(double rho, double eta_max, double tolerance, py::object profile)
    {
        std::vector<double> prof;
        if (!profile.is_none()) prof = profile.cast<std::vector<double>>();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_correlation_table_create(rho, prof.empty() ? nullptr : prof.data(), (int)prof.size(),
                                               eta_max, tolerance, &t_);
        }
        check(st);
        check(turb_correlation_table_info_get(t_, &info_));
    }
    ~CorrelationTable() { turb_correlation_table_destroy(t_); }
    CorrelationTable(const CorrelationTable &) = delete;
    CorrelationTable &operator=(const CorrelationTable &) = delete;

    py::tuple eval(darray eta)
    {
        darray bp(eta.request().shape), bq(eta.request().shape);
        check(turb_correlation_table_eval(t_, (size_t)eta.size(), eta.data(), bp.mutable_data(),
                                          bq.mutable_data()));
        return py::make_tuple(bp, bq);
    }
    const turb_correlation_table_info &info() const { return info_; }

  private:
    turb_correlation_table *t_ = nullptr;
    turb_correlation_table_info info_{};
};

// Inputs of turb_params as a dict; the Python Params class owns the names.
turb_params params_from_dict(const py::dict &d, std::vector<double> &profile_storage)
{
    turb_params p;
    turb_params_default(&p);
    auto get = [&](const char *k, double &dst) {
        if (d.contains(k) && !d[k].is_none()) dst = d[k].cast<double>();
    };
    get("cn2", p.cn2);
    get("distance", p.distance);
    get("focal_length", p.focal_length);
    get("aperture", p.aperture);
    get("f_number", p.f_number);
    get("wavelength", p.wavelength);
    get("pixel_pitch", p.pixel_pitch);
    get("height", p.height);
    get("outer_scale", p.outer_scale);
    if (d.contains("cn2_profile") && !d["cn2_profile"].is_none()) {
        profile_storage = d["cn2_profile"].cast<std::vector<double>>();
        p.cn2_profile = profile_storage.data();
        p.cn2_profile_len = (int)profile_storage.size();
    }
    return p;
}

py::dict params_to_dict(const turb_params &p)
{
    py::dict d;
    d["cn2"] = p.cn2;
    d["distance"] = p.distance;
    d["focal_length"] = p.focal_length;
    d["aperture"] = p.aperture;
    d["f_number"] = p.f_number;
    d["wavelength"] = p.wavelength;
    d["pixel_pitch"] = p.pixel_pitch;
    d["height"] = p.height;
    d["outer_scale"] = p.outer_scale;
    d["aperture_m"] = p.aperture_m;
    d["outer_scale_m"] = p.outer_scale_m;
    d["cn2_path"] = p.cn2_path;
    d["fresnel_number"] = p.fresnel_number;
    d["gamma"] = p.gamma;
    d["sigma_aa"] = p.sigma_aa;
    d["sigma_px"] = p.sigma_px;
    d["theta_d"] = p.theta_d;
    d["f_theta_d_px"] = p.f_theta_d_px;
    d["rho"] = p.rho;
    return d;
}

class Context {
  public:
    explicit Context(py::object device)
    {
        std::string spec = device.is_none() ? "" : device.cast<std::string>();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_context_create(spec.c_str(), &ctx_);
        }
        check(st);
    }
    ~Context() { turb_context_destroy(ctx_); }
    Context(const Context &) = delete;
    Context &operator=(const Context &) = delete;

    std::string device_name() const { return turb_context_device_name(ctx_); }
    int programs_built() const { return turb_context_programs_built(ctx_); }

    py::array_t<float> gaussian_noise(uint64_t seed, uint64_t stream, size_t n)
    {
        py::array_t<float> out((py::ssize_t)n);
        float *o = out.mutable_data();
        turb_status st;
        {
            py::gil_scoped_release nogil;
            st = turb_gaussian_noise(ctx_, seed, stream, n, o);
        }
        check(st);
        return out;
    }
    turb_context *get() const { return ctx_; }

  private:
    turb_context *ctx_ = nullptr;
};

} // namespace

PYBIND11_MODULE(_turb, m)
{
    m.doc() = "Low-level binding of libturb (use the turb package instead).";

    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const turb_exception &e) {
            py::object raise = py::module_::import("turb._errors").attr("_from_status");
            py::object exc = raise(e.status, e.message);
            PyErr_SetObject(exc.get_type().ptr(), exc.ptr());
        }
    });

    m.attr("VERSION_MAJOR") = TURB_VERSION_MAJOR;
    m.attr("VERSION_MINOR") = TURB_VERSION_MINOR;
    m.attr("VERSION_PATCH") = TURB_VERSION_PATCH;
    m.def("version_string", &turb_version_string);
    m.def("strerror", [](int st) { return std::string(turb_strerror((turb_status)st)); });

    m.def("gamma", &gamma_v, py::arg("q"));
    m.def("fresnel_number", [](double D, double lam, double L) {
        double q;
        check(turb_fresnel_number(D, lam, L, &q));
        return q;
    });
    m.def("correlation", &correlation_v, py::arg("eta"), py::arg("rho"));
    m.def("spectrum", &spectrum_v, py::arg("k"), py::arg("rho"), py::arg("f_theta_d_px"));

    py::class_<CorrelationTable>(m, "CorrelationTable")
        .def(py::init<double, double, double, py::object>(), py::arg("rho"), py::arg("eta_max"),
             py::arg("tolerance"), py::arg("profile"))
        .def("eval", &CorrelationTable::eval)
        .def_property_readonly("rho", [](const CorrelationTable &t) { return t.info().rho; })
        .def_property_readonly("eta_max", [](const CorrelationTable &t) { return t.info().eta_max; })
        .def_property_readonly("n_nodes", [](const CorrelationTable &t) { return t.info().n_nodes; })
        .def_property_readonly("max_error", [](const CorrelationTable &t) { return t.info().max_error; })
        .def_property_readonly("c_inf", [](const CorrelationTable &t) { return t.info().c_inf; });

    m.def("derive", [](const py::dict &d) {
        std::vector<double> storage;
        turb_params p = params_from_dict(d, storage);
        check(turb_params_derive(&p));
        return params_to_dict(p);
    });
    m.def("preset", [](const std::string &name) {
        turb_params p;
        check(turb_params_preset(name.c_str(), &p));
        return params_to_dict(p);
    });

    py::class_<Context>(m, "Context")
        .def(py::init<py::object>(), py::arg("device"))
        .def_property_readonly("device_name", &Context::device_name)
        .def_property_readonly("programs_built", &Context::programs_built)
        .def("gaussian_noise", &Context::gaussian_noise, py::arg("seed"), py::arg("stream"), py::arg("n"));

    m.def("list_devices", []() {
        char buf[16384];
        check(turb_list_devices(buf, sizeof buf));
        return std::string(buf);
    });
}
